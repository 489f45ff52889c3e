"""Several processes (``jax.distributed``): one per host, each driving its local devices;
the flags' checks and the initialization."""

from __future__ import annotations


import jax




def check_distributed_flags(coordinator: str | None, num_processes: int | None,
                            process_id: int | None, auto: bool = False) -> bool:
    """Validate the multi-process flags; True if this run is distributed.

    Without ``auto`` (``--distributed``) it is all three of --coordinator, --num-processes,
    --process-id or none; with it, any of them given override what JAX detects. Raises
    ValueError naming the flag at fault."""
    given = {"--coordinator": coordinator, "--num-processes": num_processes,
             "--process-id": process_id}
    if not auto and any(v is not None for v in given.values()):
        missing = [k for k, v in given.items() if v is None]
        if missing:
            raise ValueError(
                f"{', '.join(missing)}: required with "
                f"{', '.join(k for k in given if k not in missing)} (give --coordinator "
                "HOST:PORT, --num-processes N and --process-id I together, or --distributed "
                "to let JAX detect them)"
            )
    if coordinator is not None:
        host, sep, port = coordinator.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"--coordinator: expected HOST:PORT (port 1-65535), got "
                             f"{coordinator!r}")
    if num_processes is not None and num_processes < 1:
        raise ValueError(f"--num-processes: must be at least 1, got {num_processes}")
    if process_id is not None:
        if process_id < 0:
            raise ValueError(f"--process-id: must be at least 0, got {process_id}")
        if num_processes is not None and process_id >= num_processes:
            raise ValueError(f"--process-id: must be below --num-processes {num_processes} "
                             f"(0..{num_processes - 1}), got {process_id}")
    return auto or coordinator is not None


def init_distributed(coordinator: str | None = None, num_processes: int | None = None,
                     process_id: int | None = None, auto: bool = False) -> bool:
    """``jax.distributed.initialize`` from the CLI flags (see ``check_distributed_flags``).

    Returns False (and does nothing) for a single-process run. Must run before anything
    uses JAX (this process's backend must not exist yet). CPU processes exchange data
    through gloo (``jax_cpu_collectives_implementation``, unless set otherwise already); GPU
    ones through NCCL. With explicit flags the cluster auto-detection is off, so under
    Slurm/Open MPI each process still sees all its host's devices (JAX_LOCAL_DEVICE_IDS, if
    set, restricts them)."""
    if not check_distributed_flags(coordinator, num_processes, process_id, auto):
        return False
    if jax.config.jax_cpu_collectives_implementation is None:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kwargs = {} if auto else {"cluster_detection_method": "deactivate"}
    try:
        jax.distributed.initialize(coordinator_address=coordinator,
                                   num_processes=num_processes, process_id=process_id,
                                   **kwargs)
    except RuntimeError as e:  # JAX refuses once a backend exists
        raise RuntimeError(
            f"jax.distributed.initialize must run before any JAX computation ({e}): "
            "something used JAX before dnpr train parsed its flags"
        ) from e
    except ValueError as e:  # only --distributed leaves JAX something to find
        raise ValueError(
            f"--distributed: JAX could not detect the cluster ({e}); give --coordinator, "
            "--num-processes and --process-id"
        ) from e
    return True
