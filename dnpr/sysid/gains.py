"""Joint PD gains from a tracking log: cross-entropy search, then gradient refinement.

1. The log is put on the simulator's grid (physics rate, linear interpolation): step k
   tracks the command at t_{k+1}, and the simulated state after it is compared with the
   measured one at t_{k+1}. Residuals are normalized per joint by the RMS of the measured
   tracking error (q - q_cmd, qd - qd_cmd), so every joint and both signals weigh alike;
   a joint's cost is the mean of its squared normalized residuals (0: perfect; ~1: no
   better than assuming perfect tracking).
2. Cross-entropy method (the paper): a population of (log kp, log kd) per joint is
   simulated in one vmapped call; the first population is uniform over the search box,
   later ones Gaussian (full 2x2 covariance per joint: the good gains lie along a valley
   of nearly constant kd/kp) around the elites. Elites are chosen **per joint** from that
   joint's own cost: the loss is a sum over joints and each joint's tracking depends
   mostly on its own gains, so one population serves six 2-D searches at once (the
   remaining inertial coupling acts as noise on the selection). From the second
   iteration on, the ranking weighs q and qd by the best member's residuals (as in 3).
3. Refinement: per-joint Levenberg-Marquardt (Gauss-Newton) on all residuals, with their
   Jacobian by forward-mode AD through the whole simulated log: two tangents (every
   joint's log kp at once, every joint's log kd at once) give each joint's own 2-column
   Jacobian, cross-joint terms lumped in (small; a joint's step is kept only if its own
   cost falls). Residuals are weighted by the inverse of their own RMS per joint and
   signal, updated as the fit improves (iteratively reweighted least squares: at the fit
   the RMS is the sensor noise, so this is maximum likelihood; with the tracking-error
   normalization the noisy velocities swamp the positions and the wrists, whose inertial
   tracking error is tiny, came out 10-30% off).
   Why forward mode and Gauss-Newton, measured: the loss has long curved valleys (a
   joint's response depends mostly on kd/kp, its scale only through the small inertial
   error). Reverse mode works on this arm-only model (no constraint rows, so MJX runs no
   solver while-loop; the full gradient cost 0.14 s against 3.7 s for 12 forward
   tangents on the CPU), but L-BFGS-B on that gradient stalled in the valleys (a wrist
   21% off, with a lower loss at the truth; float32 line searches). Gauss-Newton steps
   cross them in 3-5 iterations.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from dnpr.config import EnvConfig
from dnpr.envs import ur5e
from dnpr.sysid.arm import batched_simulate, get_arm
from dnpr.sysid.fragment import write_fragment
from dnpr.sysid.logs import LogError, TrackingLog, as_log

KP_RANGE = (500.0, 50000.0)
"""Search box of the stiffness [Nm/rad] (log-uniform first population)."""
KD_RANGE = (5.0, 2000.0)
"""Search box of the damping [Nm s/rad]."""
MIN_STD = 0.01
"""Floor of the CEM standard deviation in log-gain (1%): keeps the search alive."""


@struct.dataclass
class Problem:
    """A log on the simulator's grid. q0, qd0 [6]; *_ref, *_obs [K, 6]; *_scale [6]."""

    q0: jax.Array
    qd0: jax.Array
    q_ref: jax.Array
    qd_ref: jax.Array
    q_obs: jax.Array
    qd_obs: jax.Array
    q_scale: jax.Array
    qd_scale: jax.Array


def make_problem(log: TrackingLog, cfg: EnvConfig, duration: float | None = None) -> Problem:
    """Interpolate the log onto the physics grid (first ``duration`` seconds, default all)."""
    h = cfg.physics_dt
    t = log.t - log.t[0]
    if duration is not None:
        if not (isinstance(duration, (int, float, np.number)) and math.isfinite(duration)
                and duration > 0):
            raise LogError(f"duration must be a positive number of seconds, got {duration!r}")
        if duration > t[-1] + 1e-9:
            warnings.warn(f"the log spans {t[-1]:.2f} s, less than the duration {duration:g} s "
                          "asked for: all of it is used", stacklevel=3)
    span = t[-1] if duration is None else min(float(duration), t[-1])
    k = int(np.floor(span / h + 1e-6))
    if k < 10:
        raise LogError(f"log spans {span:.3f} s, fewer than 10 simulator steps of {h:.4f} s")
    ts = h * np.arange(1, k + 1)
    at = lambda x: np.stack([np.interp(ts, t, x[:, j]) for j in range(6)], -1)
    q_ref, qd_ref, q_obs, qd_obs = at(log.q_cmd), at(log.qd_cmd), at(log.q), at(log.qd)
    rms = lambda x: np.sqrt(np.mean(x**2, 0))
    f = lambda x: jnp.asarray(x, jnp.float32)
    return Problem(f(log.q[0]), f(log.qd[0]), f(q_ref), f(qd_ref), f(q_obs), f(qd_obs),
                   f(np.maximum(rms(q_obs - q_ref), 1e-6)),
                   f(np.maximum(rms(qd_obs - qd_ref), 1e-4)))


def joint_costs(p: Problem, q, qd):
    """Per-joint cost [..., 6] of simulated q, qd [..., K, 6]: mean squared normalized residual."""
    rq = (q - p.q_obs) / p.q_scale
    rqd = (qd - p.qd_obs) / p.qd_scale
    return 0.5 * (jnp.mean(rq**2, -2) + jnp.mean(rqd**2, -2))


def simulate_theta(cfg: EnvConfig, p: Problem, theta):
    """theta [12] = (log kp [6], log kd [6]) -> simulated q, qd [K, 6]."""
    q, qd, _ = get_arm(cfg).simulate(jnp.exp(theta[:6]), jnp.exp(theta[6:]), p.q0, p.qd0,
                                     p.q_ref, p.qd_ref)
    return q, qd


def population_rms(cfg: EnvConfig, p: Problem, theta):
    """RMS residual of q [rad] and qd [rad/s] per member and joint, each [P, 6], for a
    population theta [P, 12] (one vmapped simulation); non-finite runs give inf."""
    theta = np.asarray(theta, np.float32)
    q, qd, _ = batched_simulate(cfg, np.exp(theta[:, :6]), np.exp(theta[:, 6:]), p.q0, p.qd0,
                                p.q_ref, p.qd_ref)
    rms = lambda a, b: np.sqrt(np.mean((a.astype(np.float64) - np.asarray(b)) ** 2, 1))
    out = rms(q, p.q_obs), rms(qd, p.qd_obs)
    return tuple(np.where(np.isfinite(x), x, np.inf) for x in out)


def _bounds(kp_range, kd_range):
    lo = np.log([kp_range[0]] * 6 + [kd_range[0]] * 6)
    hi = np.log([kp_range[1]] * 6 + [kd_range[1]] * 6)
    return lo, hi


def cem(cfg: EnvConfig, p: Problem, key, population: int = 1024, iterations: int = 6,
        elite_frac: float = 0.1, kp_range=KP_RANGE, kd_range=KD_RANGE, progress=None):
    """Cross-entropy search with per-joint elites -> (mean [12], std [12], history).

    Each joint's (log kp, log kd) is Gaussian with a full 2x2 covariance: the elites lie
    along a valley of nearly constant kd/kp, which a diagonal one would sample poorly. The
    first ranking uses the tracking-error normalization, later ones weigh q and qd by the
    inverse square of the previous best member's residual (as ``refine`` does).
    """
    lo, hi = _bounds(kp_range, kd_range)
    n_elite = max(6, int(round(elite_frac * population)))
    mean = 0.5 * (lo + hi)
    chol = np.zeros((6, 2, 2))
    scale_q, scale_qd = np.asarray(p.q_scale, np.float64), np.asarray(p.qd_scale, np.float64)
    history = []
    for it in range(iterations):
        key, k = jax.random.split(key)
        if it == 0:
            theta = np.asarray(jax.random.uniform(k, (population, 12)), np.float64) * (hi - lo) + lo
        else:
            eps = np.asarray(jax.random.normal(k, (population, 6, 2)), np.float64)
            pair = mean.reshape(2, 6).T[None] + np.einsum("jab,pjb->pja", chol, eps)  # [P, 6, 2]
            theta = np.clip(np.concatenate([pair[..., 0], pair[..., 1]], -1), lo, hi)
        rq, rqd = population_rms(cfg, p, theta)
        c = 0.5 * ((rq / scale_q) ** 2 + (rqd / scale_qd) ** 2)
        best = np.argmin(c, 0)
        # reweight by the best member's residual (noise estimate) for the next ranking
        scale_q = np.maximum(rq[best, np.arange(6)], 1e-7)
        scale_qd = np.maximum(rqd[best, np.arange(6)], 1e-5)
        for j in range(6):
            elite = theta[np.argsort(c[:, j])[:n_elite]][:, [j, 6 + j]]
            mean[[j, 6 + j]] = elite.mean(0)
            cov = np.cov(elite.T) + MIN_STD**2 * np.eye(2)
            chol[j] = np.linalg.cholesky(cov)
        history.append({"iteration": it, "best_rms_q": rq[best, np.arange(6)].tolist(),
                        "best_rms_qd": rqd[best, np.arange(6)].tolist()})
        if progress:
            progress(f"CEM {it + 1}/{iterations}: best rms q per joint [rad] "
                     f"{np.array2string(scale_q, precision=2)}; kp "
                     f"{np.array2string(np.exp(mean[:6]), precision=0)} kd "
                     f"{np.array2string(np.exp(mean[6:]), precision=1)}")
    std = np.concatenate([chol[:, 0, 0], np.sqrt(chol[:, 1, 0] ** 2 + chol[:, 1, 1] ** 2)])
    return mean, std, history


def raw_residuals(cfg: EnvConfig, p: Problem, theta):
    """Simulated minus measured [K, 2, 6] (q in rad, qd in rad/s) for theta [12]."""
    q, qd = simulate_theta(cfg, p, theta)
    return jnp.stack([q - p.q_obs, qd - p.qd_obs], 1)


@functools.lru_cache(maxsize=4)
def _residuals_and_jacobian(cfg: EnvConfig):
    """(theta, p) -> (J [K, 2, 6, 2], residuals [K, 2, 6]): two tangents, every joint's
    log kp at once and every joint's log kd at once."""

    def f(s, theta, p):
        shift = jnp.concatenate([jnp.full(6, s[0]), jnp.full(6, s[1])])
        return (raw_residuals(cfg, p, theta + shift),) * 2

    jac = jax.jacfwd(f, has_aux=True)
    return jax.jit(lambda theta, p: jac(jnp.zeros(2), theta, p))


def refine(cfg: EnvConfig, p: Problem, theta0, iterations: int = 12, kp_range=KP_RANGE,
           kd_range=KD_RANGE, progress=None):
    """Per-joint reweighted Levenberg-Marquardt from theta0 -> (theta [12], noise [2, 6], history).

    Each evaluation is one simulation with two tangents (all log kp, all log kd): joint j's
    residuals respond mostly to joint j's gains, so this gives each joint's 2x2 Gauss-Newton
    system (the cross-joint terms it lumps in are small; each joint's step is accepted only
    if its own cost falls, else it is damped and retried). noise: the residual RMS per
    signal (q rad, qd rad/s) and joint at the result.
    """
    jac_fn = _residuals_and_jacobian(cfg)
    lo, hi = _bounds(kp_range, kd_range)
    evaluate = lambda th: tuple(np.asarray(x, np.float64)
                                for x in jac_fn(jnp.asarray(th, jnp.float32), p))
    idx = [[j, 6 + j] for j in range(6)]
    floor = np.array([1e-7, 1e-5])
    theta = np.asarray(theta0, np.float64).copy()
    J, e = evaluate(theta)
    base_J, base_e = [J[:, :, j] for j in range(6)], [e[:, :, j] for j in range(6)]
    sigma = [np.maximum(np.sqrt(np.mean(x**2, 0)), floor) for x in base_e]
    cost = lambda j, res: float(np.mean((res / sigma[j]) ** 2))
    lam, history = np.full(6, 1e-3), []
    # converged (a step under 0.1%, taken or not: a rejected step that small means the
    # cost is at its minimum within the noise) or given up (damping > 1e4)
    done = np.zeros(6, bool)
    for it in range(iterations):
        cand = theta.copy()
        for j in np.flatnonzero(~done):
            Jw = (base_J[j] / sigma[j][:, None]).reshape(-1, 2)
            r = (base_e[j] / sigma[j]).ravel()
            A = Jw.T @ Jw
            delta = -np.linalg.solve(A + lam[j] * np.diag(np.diag(A)) + 1e-12 * np.eye(2), Jw.T @ r)
            step = np.clip(delta, -0.5, 0.5)
            cand[idx[j]] = np.clip(theta[idx[j]] + step, lo[idx[j]], hi[idx[j]])
        J, e = evaluate(cand)
        accepted, steps = [], np.abs(cand - theta)
        for j in np.flatnonzero(~done):
            new_e = e[:, :, j]
            if np.all(np.isfinite(new_e)) and cost(j, new_e) < cost(j, base_e[j]):
                theta[idx[j]], base_J[j], base_e[j] = cand[idx[j]], J[:, :, j], new_e
                sigma[j] = np.maximum(np.sqrt(np.mean(new_e**2, 0)), floor)
                lam[j] /= 3
                accepted.append(int(j))
            else:
                lam[j] *= 10
            done[j] = steps[idx[j]].max() < 1e-3 or lam[j] > 1e4  # (an accept lowers lam)
        history.append({"iteration": it, "accepted": accepted,
                        "step": float(steps.max())})
        if progress:
            progress(f"Gauss-Newton {it + 1}/{iterations}: steps accepted for joints {accepted}, "
                     f"largest change {100 * steps.max():.2f}% of a gain")
        if done.all():
            break
    return theta, np.stack([np.sqrt(np.mean(x**2, 0)) for x in base_e], -1), history


@dataclasses.dataclass
class GainsFit:
    """Identified gains. kp, kd [6] refined; kp_cem, kd_cem the CEM estimate, cem_std its
    elite spread in log gain [12]; cost, cost_cem per joint with the tracking-error
    normalization (see the module docstring); rms_q [rad], rms_qd [rad/s] per joint of the
    refined fit (~ the sensor noise when the model fits) and rms_q_cem, rms_qd_cem of the
    CEM estimate; saturated: fraction of steps at the torque limit per joint in the fitted
    simulation (should be 0: see ``motions.MAX_ACCELERATION``); seconds per stage."""

    kp: np.ndarray
    kd: np.ndarray
    kp_cem: np.ndarray
    kd_cem: np.ndarray
    cem_std: np.ndarray
    cost: np.ndarray
    cost_cem: np.ndarray
    rms_q: np.ndarray
    rms_qd: np.ndarray
    rms_q_cem: np.ndarray
    rms_qd_cem: np.ndarray
    saturated: np.ndarray
    history: list
    seconds: dict

    @property
    def error(self) -> float:
        """Total fit error: mean over joints of the normalized cost."""
        return float(np.mean(self.cost))

    def summary(self) -> str:
        rows = [f"{'joint':>13} {'kp':>9} {'kd':>8} {'kp CEM':>9} {'kd CEM':>8} {'cost':>7} "
                f"{'rms q [rad]':>11} {'rms qd':>8}"]
        for j in range(6):
            rows.append(f"{ur5e.JOINT_NAMES[j]:>13} {self.kp[j]:9.1f} {self.kd[j]:8.2f} "
                        f"{self.kp_cem[j]:9.1f} {self.kd_cem[j]:8.2f} {self.cost[j]:7.4f} "
                        f"{self.rms_q[j]:11.2e} {self.rms_qd[j]:8.2e}")
        rows.append(f"fit error {self.error:.4g} (CEM {np.mean(self.cost_cem):.4g}); "
                    + ", ".join(f"{k} {v:.1f} s" for k, v in self.seconds.items()))
        return "\n".join(rows)


def identify_gains(log, population: int = 1024, iterations: int = 6, elite_frac: float = 0.1,
                   refine_iterations: int = 12, key=None, cfg: EnvConfig | None = None,
                   duration: float | None = None, kp_range=KP_RANGE, kd_range=KD_RANGE,
                   out: str | None = None, progress=None) -> GainsFit:
    """Per-joint stiffness and damping that make the simulator track like the log.

    ``log``: CSV path, mapping of columns or TrackingLog (columns: ``dnpr.sysid.logs``).
    ``duration`` [s] crops the log (CPU runs); ``out`` writes the config fragment
    (``env: {kp, kd}``, see ``write_fragment``); ``progress``: a callable taking a line.
    """
    cfg = cfg or EnvConfig()
    log = as_log(log)
    p = make_problem(log, cfg, duration)
    key = jax.random.PRNGKey(0) if key is None else key
    t0 = time.perf_counter()
    mean, std, history = cem(cfg, p, key, population, iterations, elite_frac, kp_range,
                             kd_range, progress)
    t1 = time.perf_counter()
    theta, _, refine_history = refine(cfg, p, mean, refine_iterations, kp_range, kd_range,
                                      progress)
    t2 = time.perf_counter()
    q, qd, tau = batched_simulate(cfg, np.exp([theta[:6], mean[:6]]),
                                  np.exp([theta[6:], mean[6:]]), p.q0, p.qd0, p.q_ref, p.qd_ref,
                                  pad_to=population)
    saturated = np.mean(np.abs(tau[0]) >= ur5e.TORQUE_LIMIT * (1 - 1e-4), 0)
    if progress and saturated.any():
        progress("warning: the fitted simulation saturates the torque of joint(s) "
                 + ", ".join(f"{ur5e.JOINT_NAMES[j]} ({100 * saturated[j]:.0f}% of steps)"
                             for j in np.flatnonzero(saturated))
                 + ": lower the excitation's acceleration")
    cost = np.asarray(joint_costs(p, q, qd))
    rms = lambda a, b: np.sqrt(np.mean((a - np.asarray(b)) ** 2, 0))
    fit = GainsFit(kp=np.exp(theta[:6]), kd=np.exp(theta[6:]), kp_cem=np.exp(mean[:6]),
                   kd_cem=np.exp(mean[6:]), cem_std=std, cost=cost[0], cost_cem=cost[1],
                   rms_q=rms(q[0], p.q_obs), rms_qd=rms(qd[0], p.qd_obs),
                   rms_q_cem=rms(q[1], p.q_obs),
                   rms_qd_cem=rms(qd[1], p.qd_obs), saturated=saturated,
                   history=history + refine_history,
                   seconds={"cem": t1 - t0, "refine": t2 - t1})
    if out:
        write_fragment(out, fit.kp, fit.kd, f"fit error {fit.error:.4g} over "
                       f"{p.q_ref.shape[0] * cfg.physics_dt:.2f} s of log")
    return fit
