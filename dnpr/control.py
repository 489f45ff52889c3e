"""Eq. (1) of the paper: joint accelerations -> position/velocity estimates and targets.

The ONE integrator of the project: the env, the planner and the exporter all call these
functions, so a plan integrates exactly as training did (paper III-A-3, III-B-2).

  q_t  = q_{t-1} + qd_{t-1} dt + 1/2 qdd_t dt^2
  qd_t = qd_{t-1} + qdd_t dt

Per 50 ms step the acceleration is held constant; the physics (120 Hz) and the robot
(480/500 Hz) get the same curve sampled finer (`upsample`), so position and velocity agree
at every 50 ms knot whatever the rate.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

UR5E_MAX_JOINT_SPEED = jnp.pi  # rad/s, every joint of the UR5e


def clip_jerk(qdd_cmd, qdd_prev, max_step):
    """Limit the change of acceleration per policy step to ``max_step`` [rad/s^2]."""
    return qdd_prev + jnp.clip(qdd_cmd - qdd_prev, -max_step, max_step)


def limit_speed(qdd, qd_prev, dt, max_speed=UR5E_MAX_JOINT_SPEED):
    """Clip acceleration so that qd_prev + qdd dt stays within +-max_speed.

    Keeps eq. (1) exact with the returned acceleration while no planned velocity exceeds
    the robot's joint speed limit.
    """
    lo = (-max_speed - qd_prev) / dt
    hi = (max_speed - qd_prev) / dt
    return jnp.clip(qdd, jnp.minimum(lo, 0.0), jnp.maximum(hi, 0.0))


def integrate(q, qd, qdd, dt):
    """Eq. (1): one step of constant acceleration. Shapes [..., 6] -> ([..., 6], [..., 6])."""
    return q + qd * dt + 0.5 * qdd * dt**2, qd + qdd * dt


def command(q, qd, qdd_prev, action, action_scale, max_jerk_step, dt, q_home=None,
            hold_kp=0.0, hold_kd=0.0, action_delta=0.0):
    """Normalized action [..., 6] in [-1, 1] -> (qdd, q_next, qd_next) under eq. (1).

    The action is the requested acceleration over ``action_scale``; the change from the
    previous acceleration is clipped (jerk limit), then the acceleration is reduced where
    it would push a joint past the UR5e speed limit. With ``hold_kp``/``hold_kd`` > 0 (an
    option, off in the paper) the request also gets -hold_kp (q - q_home) - hold_kd qd: a
    feedback on the planner's own estimates (no sensor), so zero-mean exploration noise
    stays near home instead of drifting as its double integral. With ``action_delta`` > 0
    (the authors' draft, 0.2; off in the paper) the action is the change of the normalized
    acceleration instead: request = clip(qdd_prev / action_scale + action_delta * action,
    -1, 1) * action_scale, so a zero action keeps the previous acceleration.
    """
    a = jnp.clip(action, -1.0, 1.0)
    if action_delta:  # static: off is the paper's path
        a = jnp.clip(qdd_prev / action_scale + action_delta * a, -1.0, 1.0)
    request = a * action_scale
    if q_home is not None and (hold_kp or hold_kd):  # static: off is the paper's path
        request = request - hold_kp * (q - q_home) - hold_kd * qd
    qdd = clip_jerk(request, qdd_prev, max_jerk_step)
    qdd = limit_speed(qdd, qd, dt)
    q_next, qd_next = integrate(q, qd, qdd, dt)
    return qdd, q_next, qd_next


def upsample(q, qd, qdd, dt, n):
    """Targets at the n sub-ticks of one step: tau = dt/n, 2dt/n, ..., dt.

    q, qd, qdd: [..., 6] at the start of the step. Returns (q_ref, qd_ref), each [n, ..., 6];
    the last sub-tick equals ``integrate(q, qd, qdd, dt)``.
    """
    tau = (jnp.arange(1, n + 1) * (dt / n)).reshape((n,) + (1,) * jnp.ndim(q))
    return q + qd * tau + 0.5 * qdd * tau**2, qd + qdd * tau


def resample_trajectory(q0, qd0, qdd, dt, hz):
    """A whole 20 Hz plan at ``hz``: q0, qd0 [6], qdd [T, 6] -> t [N+1], q, qd, qdd [N+1, 6].

    ``hz * dt`` must be an integer (120, 480, 500 Hz for dt = 50 ms); row 0 is the start.
    """
    if isinstance(hz, bool) or not isinstance(hz, (int, float, np.number)) or not np.isfinite(hz):
        raise ValueError(f"hz must be a finite rate [Hz], got {hz!r}")
    n = round(hz * dt)
    if abs(n - hz * dt) > 1e-6 or n < 1:
        raise ValueError(f"{hz} Hz does not divide the {dt * 1000:.0f} ms step into whole ticks")
    qdd = jnp.asarray(qdd)
    T = qdd.shape[0]
    # knots at the start of each 50 ms step, from eq. (1)
    qs, qds = [jnp.asarray(q0)], [jnp.asarray(qd0)]
    for t in range(T):
        qn, qdn = integrate(qs[-1], qds[-1], qdd[t], dt)
        qs.append(qn)
        qds.append(qdn)
    q_k, qd_k = jnp.stack(qs[:-1]), jnp.stack(qds[:-1])  # [T, 6]
    tau = jnp.arange(0, n) * (dt / n)  # sub-ticks within a step, from its start
    q_f = q_k[:, None] + qd_k[:, None] * tau[None, :, None] + 0.5 * qdd[:, None] * tau[None, :, None] ** 2
    qd_f = qd_k[:, None] + qdd[:, None] * tau[None, :, None]
    q_f = jnp.concatenate([q_f.reshape(T * n, -1), qs[-1][None]])
    qd_f = jnp.concatenate([qd_f.reshape(T * n, -1), qds[-1][None]])
    acc = jnp.concatenate([jnp.repeat(qdd, n, axis=0), qdd[-1:]])
    t = np.arange(T * n + 1) * (dt / n)  # float64: servoJ ticks must be exact
    return t, q_f, qd_f, acc
