"""Training over several processes (jax.distributed) == one process with as many devices.

Two ``dnpr train`` processes on loopback, one CPU device each, exchange data through gloo;
the reference is one process with 2 forced host devices. Both use the same 2-device mesh
program, so the results agree to float rounding of the all-reduces."""

import csv
import os
import socket
import subprocess
import sys
import time

import chex
import jax
import numpy as np
import pytest

from dnpr.config import load_config
from dnpr.envs.toy import PointMass
from dnpr.cli.train import main
from dnpr.training import check_distributed_flags, make_train, restore_checkpoint

ARGS = ["num_updates=2", "num_envs=8", "updates_per_chunk=2", "checkpoint_every=2",
        "keep_checkpoints=2", "checkpoint_env_state=true", "ppo.actor_hidden=[16,16]",
        "ppo.critic_hidden=[16,16]", "ppo.horizon=4", "ppo.num_epochs=1",
        "ppo.num_minibatches=2"]
TIMEOUT = 240  # s for all three processes together; a stuck collective must not hang CI

# The CLI, checking on the way that importing dnpr started no JAX backend (else
# jax.distributed.initialize refuses); then reports the topology and how the final env
# states were laid out: (process index, process count, global devices, local devices,
# devices holding the env batch, this process's env rows).
WORKER = """
import sys
from jax._src import xla_bridge
import dnpr, dnpr.cli, dnpr.training
assert not xla_bridge.backends_are_initialized(), "importing dnpr started a JAX backend"
result, real_run = {}, dnpr.training.run
dnpr.training.run = lambda *a, **k: result.setdefault("out", real_run(*a, **k))
dnpr.cli.main(["train", *sys.argv[1:]])
import jax
obs = result["out"]["train_state"].env_state.obs["actor"]
local = sum(s.data.shape[0] for s in obs.addressable_shards)
print("TOPOLOGY", jax.process_index(), jax.process_count(), len(jax.devices()),
      len(jax.local_devices()), len(obs.sharding.device_set), local, flush=True)
"""


def _gloo_available() -> bool:
    from jax._src.lib import _jax

    return hasattr(_jax, "make_gloo_tcp_collectives")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _child_env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items()
           if "_proxy" not in k.lower() and k not in ("XLA_FLAGS", "JAX_COORDINATOR_ADDRESS")}
    env.update(JAX_PLATFORMS="cpu", **extra)
    return env


def _wait_all(procs: dict) -> dict:
    """name -> (returncode, output); kills every process once TIMEOUT is up."""
    deadline, out = time.monotonic() + TIMEOUT, {}
    try:
        for name, p in procs.items():
            text, _ = p.communicate(timeout=max(deadline - time.monotonic(), 1))
            out[name] = (p.returncode, text)
    except subprocess.TimeoutExpired:
        for p in procs.values():
            p.kill()
        logs = {n: p.communicate()[0][-2000:] for n, p in procs.items()}
        pytest.fail(f"distributed training did not finish in {TIMEOUT} s: {logs}")
    return out


def _rows(run_dir) -> list[dict]:
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    if not _gloo_available():
        pytest.skip("this jaxlib has no gloo CPU collectives (make_gloo_tcp_collectives)")
    root = tmp_path_factory.mktemp("dist")
    worker = root / "worker.py"
    worker.write_text(WORKER)
    port = _free_port()
    common = [sys.executable, str(worker), "--env", "toy", "--no-progress"]
    procs = {
        "reference": subprocess.Popen(
            common + ["--run-dir", str(root / "ref"), *ARGS],
            env=_child_env(XLA_FLAGS="--xla_force_host_platform_device_count=2"),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True),
    }
    for i in range(2):  # one shared run dir, as on a cluster filesystem
        procs[f"process{i}"] = subprocess.Popen(
            common + ["--run-dir", str(root / "dist"), "--coordinator", f"127.0.0.1:{port}",
                      "--num-processes", "2", "--process-id", str(i), *ARGS],
            env=_child_env(JAX_COORDINATOR_BIND_ADDRESS=f"127.0.0.1:{port}"),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = _wait_all(procs)
    for name, (rc, text) in out.items():
        assert rc == 0, f"{name} exited with {rc}:\n{text[-3000:]}"
    return root, {n: text for n, (_, text) in out.items()}


def test_two_processes_match_two_devices(runs):
    root, logs = runs
    topo = {n: next(line.split()[1:] for line in t.splitlines() if line.startswith("TOPOLOGY"))
            for n, t in logs.items()}
    # Each process held half of the 8 envs; the reference both halves, on its 2 devices.
    assert topo == {"reference": ["0", "1", "2", "2", "2", "8"],
                    "process0": ["0", "2", "2", "1", "2", "4"],
                    "process1": ["1", "2", "2", "1", "2", "4"]}
    assert "done: 2 updates" in logs["process0"] and "done:" not in logs["process1"]

    # Process 0 alone wrote the logs and the export: one row per update, not one per process.
    ref, dist = _rows(root / "ref"), _rows(root / "dist")
    assert [r["update"] for r in dist] == [r["update"] for r in ref] == ["1", "2"]
    for a, b in zip(ref, dist):
        for k in a:
            if k != "wall_time":
                np.testing.assert_allclose(float(b[k]), float(a[k]), rtol=1e-4, atol=1e-6,
                                           err_msg=k)
    assert os.path.isfile(root / "dist" / "policy" / "arrays.npz")
    # Both processes wrote their shards of the checkpoint.
    state_dir = root / "dist" / "checkpoints" / "2" / "state"
    assert {"ocdbt.process_0", "ocdbt.process_1"} <= set(os.listdir(state_dir))

    # The full train state (params, Adam moments, normalizers, the env states each process
    # held its half of, PRNG key), restored here on this process's devices.
    cfg = load_config(None, ARGS)
    fns = make_train(cfg, PointMass())
    ts_ref = restore_checkpoint(str(root / "ref"), cfg, fns)
    ts_dist = restore_checkpoint(str(root / "dist"), cfg, fns)
    assert int(ts_dist.update) == 2
    chex.assert_trees_all_close(jax.device_get(ts_dist), jax.device_get(ts_ref),
                                rtol=1e-4, atol=1e-6)
    ref_pol, dist_pol = (np.load(root / d / "policy" / "arrays.npz") for d in ("ref", "dist"))
    for k in ref_pol.files:
        np.testing.assert_allclose(dist_pol[k], ref_pol[k], rtol=1e-4, atol=1e-6, err_msg=k)


@pytest.mark.parametrize("flags, culprit", [
    (["--coordinator", "127.0.0.1:1234"], "--num-processes, --process-id: required"),
    (["--num-processes", "2", "--process-id", "0"], "--coordinator: required"),
    (["--coordinator", "127.0.0.1", "--num-processes", "2", "--process-id", "0"],
     "--coordinator: expected HOST:PORT"),
    (["--coordinator", "h:99999", "--num-processes", "2", "--process-id", "0"],
     "--coordinator: expected HOST:PORT"),
    (["--coordinator", "h:1234", "--num-processes", "0", "--process-id", "0"],
     "--num-processes: must be at least 1"),
    (["--coordinator", "h:1234", "--num-processes", "2", "--process-id", "2"],
     "--process-id: must be below --num-processes 2"),
    (["--coordinator", "h:1234", "--num-processes", "2", "--process-id", "-1"],
     "--process-id: must be at least 0"),
    (["--distributed", "--num-processes", "2", "--process-id", "3"],
     "--process-id: must be below"),
])
def test_bad_distributed_flags(flags, culprit, capsys):
    with pytest.raises(SystemExit) as e:  # refused before anything touches JAX
        main(["train", "--env", "toy", *flags])
    assert e.value.code == 2
    assert culprit in capsys.readouterr().err


def test_distributed_flags_accepted():
    assert not check_distributed_flags(None, None, None)
    assert check_distributed_flags("[::1]:1234", 2, 1)
    assert check_distributed_flags(None, None, None, auto=True)
    assert check_distributed_flags("host:1234", None, None, auto=True)
