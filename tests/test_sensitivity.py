"""Sensitivity gradients against central differences on the same smooth score.

Scenario (smooth by construction): the shoulder pan accelerates the tray at ~4.8 m/s^2 for
0.15 s and brakes, a box with mu = 0.3 slides (mu g = 2.9 m/s^2); the outcome score depends
on friction through the slip and should not depend on mass (Coulomb sliding is mass-free).
Measured here (BUILD_NOTES.md): d/d mu by raw forward AD 2.08, by central differences 0.47
(eps 0.01), -0.35 (eps 0.005), 1.16 (eps 0.05), 0.99 (eps 0.1); Gaussian-smoothed (std 0.05,
32 antithetic pairs) 0.90-1.00. Raw AD and small-step differences are unreliable; the
smoothed estimate agrees with wide differences, which is why the API defaults to it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dnpr
from dnpr import control, targets
from dnpr.envs import make_params
from dnpr.planning.api import resolve_policy
from dnpr.planning.sensitivity import (_smoothed_scores, antithetic_gradient,
                                       antithetic_stderr, central_difference, perturbations,
                                       physics_score, smoothed_gradient)

T = 10
BATCH = 64  # 32 antithetic pairs of the smoothed estimate


@pytest.fixture(scope="module")
def slide(env):
    qdd = np.zeros((T, 6), np.float32)
    qdd[:3, 0], qdd[3:6, 0] = 10.0, -10.0
    q, qd = [env.scene.home_q(0.0)], [jnp.zeros(6)]
    for t in range(T):
        a, b = control.integrate(q[-1], qd[-1], qdd[t], 0.05)
        q.append(a)
        qd.append(b)
    p = make_params((0.1, 0.1, 0.06), 0.2, 0.3, 0.0)
    f = jax.jit(jax.vmap(lambda th: physics_score(env, p, qdd, jnp.stack(q), jnp.stack(qd), th)))

    def f_batch(th):  # every call padded to one batch shape: one CPU compile, not two
        n = th.shape[0]
        return f(jnp.concatenate([th, jnp.broadcast_to(th[:1], (BATCH - n, th.shape[1]))]))[:n]

    return f_batch, jnp.array([0.2, 0.3])


def test_smoothed_gradient_agrees_with_wide_central_differences(slide):
    fb, theta = slide
    fd = np.asarray(central_difference(fb, theta, [0.1, 0.1]))
    sm = np.asarray(smoothed_gradient(fb, theta, jnp.array([0.02, 0.05]), 32, jax.random.PRNGKey(1)))
    print(f"d score / d(mass, mu): central differences (eps 0.1) {fd}, smoothed {sm}")
    assert fd[1] > 0.3  # more friction -> less slip -> better score
    assert abs(sm[1] - fd[1]) < 0.25 * abs(fd[1])
    # sliding is mass-independent: both estimates small next to the friction derivative
    assert abs(fd[0]) < 0.2 * fd[1] and abs(sm[0]) < 0.3 * fd[1]


def test_antithetic_estimate_of_a_known_quadratic_and_its_standard_error():
    """f(theta) = g . theta + theta^T A theta / 2 has gradient G = g + A theta, and the
    antithetic pair cancels the rest of the quadratic: each pair's estimate is
    (G . u) u / s^2, whose mean is G and whose spread the standard error reports; numpy,
    not JAX, computes the reference."""
    g, A = np.array([0.7, -1.3]), np.array([[2.0, 0.5], [0.5, -1.0]])
    theta, sc = np.array([0.2, 0.5]), np.array([0.02, 0.05])
    G = g + A @ theta
    f = lambda th: th @ g + 0.5 * np.einsum("ki,ij,kj->k", th, A, th)
    for K in (4, 4096):
        u = np.asarray(perturbations(jax.random.PRNGKey(K), K, jnp.asarray(sc)), np.float64)
        plus, minus = f(theta + u), f(theta - u)
        est = np.asarray(antithetic_gradient(plus, minus, u, sc))
        err = np.asarray(antithetic_stderr(plus, minus, u, sc))
        terms = (u @ G)[:, None] * u / sc**2
        np.testing.assert_allclose(est, terms.mean(0), rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(err, terms.std(0, ddof=1) / np.sqrt(K), rtol=1e-4, atol=1e-6)
    # 4096 pairs: the estimate is G within a few standard errors, which are now small
    assert np.all(np.abs(est - G) < 4 * err) and np.all(err < 0.1 * np.abs(G))
    assert np.isnan(np.asarray(antithetic_stderr(plus[:1], minus[:1], u[:1], sc))).all()


def test_api_sensitivity_runs_every_execution_in_one_call():
    """dnpr.sensitivity's default path (a 10-step plan, 2 pairs: one CPU compile, shared by
    both calls): with no perturbation every one of the 1 + 4K executions is the model's own
    (the fused layout puts each plan with its true object), and the API's result is finite
    and scores that execution."""
    box = dnpr.ObjectModel((0.1, 0.08, 0.06), 0.2, 0.5, 0.2)
    policy, env = resolve_policy(None, "yaw-90")  # the shipped bank's yaw route
    params = box.to_params(targets.target_index("yaw-90"), 0.0)
    theta = jnp.array([box.mass, box.friction], jnp.float32)
    # the key dnpr.sensitivity uses below (env, steps, chained): one compile for both
    v = np.asarray(_smoothed_scores(env, 10, False)(policy, params, theta, jnp.zeros((2, 2)),
                                             jnp.zeros((2, 2))))
    assert v.shape == (9,) and np.isfinite(v).all()
    np.testing.assert_allclose(v, v[0], atol=1e-6)
    r = dnpr.sensitivity(box, "yaw-90", samples=2, steps=10, q5=0.0)
    assert r["method"] == "smoothed" and abs(r["score"] - v[0]) < 1e-5
    grads = [r[way][name] for way in ("replanning", "physics") for name in ("mass", "friction")]
    errs = [r["stderr"][way][name] for way in ("replanning", "physics")
            for name in ("mass", "friction")]
    print(f"10-step plan, 2 pairs: score {r['score']:.4f}, gradients {np.round(grads, 3)} "
          f"+- {np.round(errs, 3)}")
    assert np.isfinite(grads).all() and np.isfinite(errs).all() and min(errs) >= 0
