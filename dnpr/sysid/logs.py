"""Joint tracking logs: the CSV format, reading, writing and validation.

CSV columns (a header row of names, any order; lines starting with '#' are comments):

  t             time [s], strictly increasing (any rate; 500 Hz from RTDE is typical)
  q_cmd_0..5    commanded joint positions [rad]   (RTDE ``target_q``)
  q_0..5        measured joint positions [rad]    (RTDE ``actual_q``)
  qd_0..5       measured joint velocities [rad/s] (RTDE ``actual_qd``)
  qd_cmd_0..5   optional commanded velocities [rad/s] (RTDE ``target_qd``); without them
                the command is differentiated (central differences)

Joint order is the UR's: shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Mapping

import numpy as np

from dnpr.envs import ur5e

GROUPS = ("q_cmd", "q", "qd")
OPTIONAL = ("qd_cmd",)
MIN_DURATION = 0.3
"""s: shorter logs hold less than one period of the slowest useful excitation."""
MIN_ROWS = 20
MIN_MOTION = 1e-3
"""rad: a joint whose command moves less than this cannot have its gains identified."""


class LogError(ValueError):
    """A tracking log is unusable; the message names the column, row or joint."""


def columns(group: str) -> list[str]:
    return [f"{group}_{j}" for j in range(6)]


REQUIRED_COLUMNS = ["t"] + [c for g in GROUPS for c in columns(g)]


@dataclasses.dataclass(frozen=True)
class TrackingLog:
    """t [N]; q_cmd, q, qd [N, 6]; qd_cmd [N, 6] (given or differentiated from q_cmd)."""

    t: np.ndarray
    q_cmd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qd_cmd: np.ndarray
    qd_cmd_given: bool = True

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def _check_finite(name: str, values: np.ndarray, t) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.reshape(len(values), -1).any(-1))[0])
        when = f" (t={t[row]:.4f} s)" if t is not None and np.isfinite(t[row]) else ""
        raise LogError(f"column {name} has NaN or inf at row {row}{when}")


def from_columns(data: Mapping[str, np.ndarray], source: str = "log") -> TrackingLog:
    """Validate named columns (``t``, ``q_cmd_0``.. or grouped ``q_cmd`` [N, 6]) -> log."""
    data = {k: np.asarray(v, np.float64) for k, v in data.items()}
    for g in GROUPS + OPTIONAL:  # grouped arrays -> per-joint columns
        if g in data:
            arr = data.pop(g)
            if arr.ndim != 2 or arr.shape[1] != 6:
                raise LogError(f"{source}: {g} must be [N, 6], got shape {arr.shape}")
            data.update({c: arr[:, j] for j, c in enumerate(columns(g))})
    missing = [c for c in REQUIRED_COLUMNS if c not in data]
    if missing:
        raise LogError(
            f"{source} is missing column(s) {', '.join(missing)} (expected t, q_cmd_0..5, "
            "q_0..5, qd_0..5; optional qd_cmd_0..5)"
        )
    t = data["t"].ravel()
    n = len(t)
    for name in REQUIRED_COLUMNS + [c for c in columns("qd_cmd") if c in data]:
        if data[name].shape != (n,):
            raise LogError(f"{source}: column {name} has {data[name].size} rows, t has {n}")
    _check_finite("t", t, None)
    for name in REQUIRED_COLUMNS[1:] + [c for c in columns("qd_cmd") if c in data]:
        _check_finite(name, data[name], t)
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.flatnonzero(step <= 0)[0]) + 1
        raise LogError(f"{source}: column t is not strictly increasing at row {i} "
                       f"(t={t[i]:.6f} s after {t[i - 1]:.6f} s)")
    if n < MIN_ROWS or t[-1] - t[0] < MIN_DURATION:
        raise LogError(f"{source} is too short to identify anything: {n} rows over "
                       f"{t[-1] - t[0]:.3f} s (need >= {MIN_ROWS} rows and >= {MIN_DURATION} s)")
    grp = lambda g: np.stack([data[c] for c in columns(g)], -1)
    q_cmd = grp("q_cmd")
    span = q_cmd.max(0) - q_cmd.min(0)
    still = [f"{ur5e.JOINT_NAMES[j]} (q_cmd_{j}, range {span[j]:.2g} rad)"
             for j in range(6) if span[j] < MIN_MOTION]
    if still:
        raise LogError(f"{source}: joint(s) {', '.join(still)} do not move: their gains cannot "
                       "be identified (run the excitation of dnpr.sysid.excitation)")
    given = all(c in data for c in columns("qd_cmd"))
    qd_cmd = grp("qd_cmd") if given else np.gradient(q_cmd, t, axis=0)
    return TrackingLog(t, q_cmd, grp("q"), grp("qd"), qd_cmd, given)


def read_log(path: str) -> TrackingLog:
    """Read and validate a tracking CSV (columns in the module docstring)."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"no log file at {path}")
    with open(path) as f:
        lines = [ln for ln in f if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise LogError(f"{path} is empty")
    names = [c.strip() for c in lines[0].split(",")]
    if len(set(names)) != len(names):
        dup = sorted({c for c in names if names.count(c) > 1})
        raise LogError(f"{path}: duplicate column(s) {', '.join(dup)}")
    rows = []
    for i, ln in enumerate(lines[1:], start=1):
        cells = ln.split(",")
        if len(cells) != len(names):
            raise LogError(f"{path}: data row {i} has {len(cells)} cells, the header {len(names)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise LogError(f"{path}: data row {i} holds a non-number: {ln.strip()[:80]}") from None
    arr = np.array(rows, np.float64).reshape(len(rows), len(names))
    return from_columns({n: arr[:, k] for k, n in enumerate(names)}, source=path)


def as_log(source) -> TrackingLog:
    """A TrackingLog, a CSV path, or a mapping of columns -> a validated TrackingLog."""
    if isinstance(source, TrackingLog):
        return source
    if isinstance(source, (str, os.PathLike)):
        return read_log(os.fspath(source))
    if isinstance(source, Mapping):
        return from_columns(source)
    raise TypeError(f"expected a log path, a mapping of columns or a TrackingLog, got "
                    f"{type(source).__name__}")


def write_log(path: str, log: TrackingLog, comment: str = "") -> str:
    """Write the CSV format above (with qd_cmd columns)."""
    names = REQUIRED_COLUMNS + columns("qd_cmd")
    data = np.column_stack([log.t, log.q_cmd, log.q, log.qd, log.qd_cmd])
    header = (f"# {comment}\n" if comment else "") + ",".join(names)
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.9g")
    return path
