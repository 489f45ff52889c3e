"""Eq. (1), jerk clip, speed limit and up-sampling against closed forms."""

import chex
import jax.numpy as jnp
import numpy as np

from dnpr import control


def test_integrate_matches_closed_form_over_steps():
    rng = np.random.default_rng(1)
    q0, qd0 = rng.normal(size=6), rng.normal(size=6)
    a = rng.normal(size=6)
    dt, n = 0.05, 7
    q, qd = jnp.asarray(q0), jnp.asarray(qd0)
    for _ in range(n):
        q, qd = control.integrate(q, qd, a, dt)
    T = n * dt
    np.testing.assert_allclose(q, q0 + qd0 * T + 0.5 * a * T**2, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(qd, qd0 + a * T, rtol=1e-5, atol=1e-5)


def test_jerk_clip_and_speed_limit():
    prev = jnp.zeros(6)
    cmd = jnp.array([40.0, -40.0, 5.0, -5.0, 10.0, 0.0])
    np.testing.assert_allclose(control.clip_jerk(cmd, prev, 10.0), [10, -10, 5, -5, 10, 0])
    qd = jnp.array([3.0, -3.0, 0, 0, 0, 0])
    out = control.limit_speed(jnp.array([10.0, -10.0, 1, 1, 1, 1]), qd, 0.05)
    np.testing.assert_allclose(qd + out * 0.05, [np.pi, -np.pi, 0.05, 0.05, 0.05, 0.05], rtol=1e-6)
    qdd, q, qd2 = control.command(jnp.zeros(6), jnp.zeros(6), jnp.zeros(6), jnp.ones(6) * 5, 40.0, 10.0, 0.05)
    chex.assert_trees_all_close(qdd, jnp.full(6, 10.0))  # action clipped to 1 -> 40, jerk -> 10


def test_upsample_agrees_with_integration_at_the_knot():
    rng = np.random.default_rng(2)
    q, qd, a = (jnp.asarray(rng.normal(size=6)) for _ in range(3))
    for n in (6, 24, 25):
        q_ref, qd_ref = control.upsample(q, qd, a, 0.05, n)
        chex.assert_shape(q_ref, (n, 6))
        qn, qdn = control.integrate(q, qd, a, 0.05)
        np.testing.assert_allclose(q_ref[-1], qn, atol=1e-6)
        np.testing.assert_allclose(qd_ref[-1], qdn, atol=1e-6)


def test_resample_trajectory_rates():
    rng = np.random.default_rng(3)
    qdd = jnp.asarray(rng.normal(size=(10, 6)))
    q0 = jnp.zeros(6)
    for hz in (120, 480, 500):
        t, q, qd, acc = control.resample_trajectory(q0, q0, qdd, 0.05, hz)
        n = round(hz * 0.05)
        assert q.shape == (10 * n + 1, 6)
        # every 50 ms knot equals eq. (1)
        qk, qdk = q0, q0
        for k in range(10):
            qk, qdk = control.integrate(qk, qdk, qdd[k], 0.05)
            np.testing.assert_allclose(q[(k + 1) * n], qk, atol=1e-5)
            np.testing.assert_allclose(qd[(k + 1) * n], qdk, atol=1e-5)
    try:
        control.resample_trajectory(q0, q0, qdd, 0.05, 333)
    except ValueError as e:
        assert "333" in str(e)
    else:
        raise AssertionError("333 Hz should be refused")
    for hz in (float("nan"), float("inf"), "500", None):
        try:
            control.resample_trajectory(q0, q0, qdd, 0.05, hz)
        except ValueError as e:
            assert "hz must be a finite rate" in str(e), e
        else:
            raise AssertionError(f"hz={hz!r} should be refused")


def test_hold_feedback_is_off_by_default_and_damps_noise():
    rng = np.random.default_rng(3)
    q, qd, prev, a = (jnp.asarray(rng.uniform(-0.5, 0.5, 6)) for _ in range(4))
    home = jnp.zeros(6)
    off = control.command(q, qd, prev, a, 40.0, 10.0, 0.05)
    # gains 0 with a home pose given: bit-identical to the paper's path
    chex.assert_trees_all_equal(off, control.command(q, qd, prev, a, 40.0, 10.0, 0.05, home))
    on = control.command(q, qd, prev, a, 40.0, 1e3, 0.05, home, 9.0, 6.0)
    np.testing.assert_allclose(on[0], 40.0 * a - 9.0 * q - 6.0 * qd, rtol=1e-6)
    # i.i.d. action noise: open loop the planned joints drift as its double integral, with
    # the feedback they stay near home (100 steps of std 0.1, i.e. 4 rad/s^2)
    noise = 0.1 * rng.normal(size=(100, 6))

    def drift(*gains):
        q, qd, qdd = jnp.zeros(6), jnp.zeros(6), jnp.zeros(6)
        for n in noise:
            qdd, q, qd = control.command(q, qd, qdd, jnp.asarray(n), 40.0, 10.0, 0.05, home,
                                         *gains)
        return float(jnp.max(jnp.abs(q)))

    assert drift(9.0, 6.0) < 0.3 < drift(0.0, 0.0)


def test_delta_action_accumulates_the_acceleration():
    # the authors' draft: the action changes the normalized acceleration by 0.2 per unit
    prev = jnp.array([0.0, 20.0, -40.0, 39.0, 0.0, 0.0])
    a = jnp.array([1.0, -1.0, -1.0, 1.0, 0.0, 3.0])
    qdd, _, _ = control.command(jnp.zeros(6), jnp.zeros(6), prev, a, 40.0, 10.0, 0.05,
                                action_delta=0.2)
    # +8, -8, clipped at -40, clipped at +40, zero keeps the previous, the action is clipped
    np.testing.assert_allclose(qdd, [8.0, 12.0, -40.0, 40.0, 0.0, 8.0], rtol=1e-6)
    # off (0) is the paper's path: the action is the acceleration, its change jerk-clipped
    qdd, _, _ = control.command(jnp.zeros(6), jnp.zeros(6), prev, a, 40.0, 10.0, 0.05)
    np.testing.assert_allclose(qdd, [10.0, 10.0, -40.0, 40.0, -0.0, 10.0], rtol=1e-6)
