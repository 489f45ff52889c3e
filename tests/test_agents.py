"""Unit tests of the PPO building blocks: GAE, loss, normalizer, networks, policy export."""

import dataclasses
import os

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dnpr.agents import normalization as norm
from dnpr.agents.gae import gae
from dnpr.agents.losses import Batch, ppo_loss, ppo_loss_terms
from dnpr.agents.networks import ar1_conditional, gaussian_log_prob, make_networks
from dnpr.agents.policy import PolicyLoadError, load_policy, make_policy, save_policy
from dnpr.config import PPOConfig, TrainConfig


# ----------------------------------------------------------------------------- GAE
def _gae_loop(r, v, nv, term, done, gamma, lam):
    """Plain-Python reference: bootstrap unless terminated, cut the trace at done."""
    T, B = r.shape
    adv = np.zeros((T, B))
    for b in range(B):
        running = 0.0
        for t in reversed(range(T)):
            target = r[t, b] if term[t, b] else r[t, b] + gamma * nv[t, b]
            delta = target - v[t, b]
            running = delta + (0.0 if done[t, b] else gamma * lam * running)
            adv[t, b] = running
    return adv, adv + v


def test_gae_matches_python_loop():
    rng = np.random.default_rng(0)
    T, B, gamma, lam = 12, 5, 0.97, 0.9
    r = rng.normal(size=(T, B))
    v = rng.normal(size=(T, B))
    last_v = rng.normal(size=(B,))
    done = (rng.random((T, B)) < 0.25).astype(np.float32)
    term = done * (rng.random((T, B)) < 0.5)  # half the episode ends are terminations
    done[3, 0], term[3, 0] = 1.0, 0.0  # make sure both cases occur
    done[5, 1], term[5, 1] = 1.0, 1.0
    final_v = rng.normal(size=(T, B))  # V(final_obs): differs from the next episode's V
    following = np.concatenate([v[1:], last_v[None]])
    nv = np.where(done > 0, final_v, following)

    adv, ret = gae(*(jnp.asarray(x, jnp.float32) for x in (r, v, nv, term, done)), gamma, lam)
    chex.assert_shape((adv, ret), (T, B))
    ref_adv, ref_ret = _gae_loop(r, v, nv, term, done, gamma, lam)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)
    # Truncation bootstraps from V(final_obs) and ignores the next episode ...
    np.testing.assert_allclose(adv[3, 0], r[3, 0] + gamma * final_v[3, 0] - v[3, 0], rtol=1e-5)
    # ... termination does not bootstrap at all.
    np.testing.assert_allclose(adv[5, 1], r[5, 1] - v[5, 1], rtol=1e-5, atol=1e-6)


# ----------------------------------------------------------------------------- loss
def test_ppo_loss_by_hand():
    cfg = PPOConfig(clip_eps=0.2, value_coef=2.0, entropy_coef=0.01, bounds_coef=0.5,
                    bounds=1.1, normalize_advantages=False)
    # N=2 samples, A=1 action. New policy: means (0.2, 1.5), log_std 0 (std 1).
    mean = np.array([[0.2], [1.5]])
    log_std = np.zeros((2, 1))
    actions = np.array([[0.5], [1.0]])
    new_lp = -0.5 * (actions - mean) ** 2 - 0.5 * np.log(2 * np.pi)  # [2, 1]
    # Old log-probs chosen so the ratios are exp(0.1) (inside) and exp(-0.5) (outside clip).
    old_lp = new_lp[:, 0] - np.array([0.1, -0.5])
    adv = np.array([1.0, -2.0])
    ratio = np.exp(new_lp[:, 0] - old_lp)
    surr = np.maximum(-adv * ratio, -adv * np.clip(ratio, 0.8, 1.2))
    actor = surr.mean()  # sample 2: ratio 0.607 clipped to 0.8, -(-2)*0.8 = 1.6 > 1.213
    np.testing.assert_allclose(surr[1], 1.6, rtol=1e-6)
    values, old_v, returns = np.array([0.5, -1.0]), np.array([0.0, -0.9]), np.array([1.0, -1.2])
    v_clip = old_v + np.clip(values - old_v, -0.2, 0.2)  # (0.2, -1.0)
    value = np.maximum((values - returns) ** 2, (v_clip - returns) ** 2).mean()  # (0.64+0.04)/2
    np.testing.assert_allclose(value, 0.34, rtol=1e-6)
    entropy = 0.5 * (1 + np.log(2 * np.pi))
    bounds = np.mean([0.0, (1.5 - 1.1) ** 2])  # only the second mean is out of bounds
    old_mean = np.array([[0.0], [1.5]])
    kl = np.mean(0.5 * (old_mean - mean)[:, 0] ** 2)  # equal stds: KL = dmu^2 / 2
    expected = actor + 0.5 * 2.0 * value - 0.01 * entropy + 0.5 * bounds

    batch = Batch(
        obs_actor=jnp.zeros((2, 3)), obs_critic=jnp.zeros((2, 4)),
        actions=jnp.asarray(actions, jnp.float32), log_probs=jnp.asarray(old_lp, jnp.float32),
        means=jnp.asarray(old_mean, jnp.float32), log_stds=jnp.zeros((2, 1)),
        values=jnp.asarray(old_v, jnp.float32), returns=jnp.asarray(returns, jnp.float32),
        advantages=jnp.asarray(adv, jnp.float32),
    )
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    loss, m = ppo_loss_terms(f32(mean), f32(log_std), f32(values), batch, cfg)
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    np.testing.assert_allclose(m["actor_loss"], actor, rtol=1e-5)
    np.testing.assert_allclose(m["value_loss"], value, rtol=1e-5)
    np.testing.assert_allclose(m["entropy"], entropy, rtol=1e-5)
    np.testing.assert_allclose(m["bounds_loss"], bounds, rtol=1e-5)
    np.testing.assert_allclose(m["approx_kl"], kl, rtol=1e-5)
    np.testing.assert_allclose(m["clip_fraction"], 0.5)
    ev = 1 - np.var(returns - values) / np.var(returns)
    np.testing.assert_allclose(m["explained_variance"], ev, rtol=1e-5)

    # Advantage normalization: (1, -2) -> (1, -1) per minibatch.
    cfg_n = dataclasses.replace(cfg, normalize_advantages=True)
    m_n = ppo_loss_terms(f32(mean), f32(log_std), f32(values), batch, cfg_n)[1]
    adv_n = np.array([1.0, -1.0])
    surr_n = np.maximum(-adv_n * ratio, -adv_n * np.clip(ratio, 0.8, 1.2))
    np.testing.assert_allclose(m_n["actor_loss"], surr_n.mean(), rtol=1e-4)


def test_ar1_noise_conditional_is_the_rollouts_distribution():
    """AR(1) exploration: the process is stationary N(0, 1) with lag-1 correlation rho, the
    step's density given eps_{t-1} is that of its fresh draw, and the loss on such a batch
    sees ratio 1 and KL 0 for the policy that collected it (rho 0: plain PPO exactly)."""
    rho, T, n, A = 0.9, 400, 256, 2
    mean = jnp.asarray([0.3, -0.2])
    log_std = jnp.log(jnp.asarray([0.5, 0.1]))
    xi = jax.random.normal(jax.random.PRNGKey(0), (T, n, A))
    eps0 = jax.random.normal(jax.random.PRNGKey(1), (n, A))  # the stationary restart

    def step(prev, x):
        eps = rho * prev + np.sqrt(1 - rho**2) * x
        a = mean + jnp.exp(log_std) * eps
        m_c, ls_c = ar1_conditional(mean, jnp.broadcast_to(log_std, prev.shape), prev, rho)
        return eps, (prev, a, gaussian_log_prob(a, m_c, ls_c), m_c, ls_c)

    _, (prev, a, lp, m_c, ls_c) = jax.lax.scan(step, eps0, xi)
    eps = prev[1:]  # eps_t for t >= 0 ... T-2
    np.testing.assert_allclose(np.var(np.asarray(eps)), 1.0, rtol=0.05)
    lag1 = np.mean(np.asarray(eps[1:] * eps[:-1])) / np.mean(np.asarray(eps**2))
    np.testing.assert_allclose(lag1, rho, atol=0.02)
    # density given eps_{t-1} = density of the fresh draw xi_t scaled by std sqrt(1 - rho^2)
    ref = np.sum(-0.5 * np.asarray(xi) ** 2 - np.asarray(log_std) - 0.5 * np.log(1 - rho**2)
                 - 0.5 * np.log(2 * np.pi), axis=-1)
    np.testing.assert_allclose(lp, ref, rtol=1e-4, atol=1e-4)
    assert ar1_conditional(mean, log_std, prev[0], 0.0) == (mean, log_std)

    cfg = PPOConfig(noise_rho=rho, normalize_advantages=False)
    N = T * n
    flat = lambda x: x.reshape((N,) + x.shape[2:])  # noqa: E731
    adv = jax.random.normal(jax.random.PRNGKey(2), (N,))
    batch = Batch(
        obs_actor=jnp.zeros((N, 1)), obs_critic=jnp.zeros((N, 1)), actions=flat(a),
        log_probs=flat(lp), means=flat(m_c), log_stds=flat(ls_c), values=jnp.zeros(N),
        returns=jnp.zeros(N), advantages=adv, noise_prev=flat(prev),
    )
    means, log_stds = jnp.broadcast_to(mean, (N, A)), jnp.broadcast_to(log_std, (N, A))
    _, m = ppo_loss_terms(means, log_stds, jnp.zeros(N), batch, cfg)
    np.testing.assert_allclose(m["actor_loss"], -np.mean(np.asarray(adv)), atol=1e-4)
    np.testing.assert_allclose(m["approx_kl"], 0.0, atol=1e-6)
    assert float(m["clip_fraction"]) == 0.0
    # the entropy reported is the policy's own (marginal) one, not the conditional's
    np.testing.assert_allclose(m["entropy"], np.sum(np.asarray(log_std)) + np.log(2 * np.pi * np.e),
                               rtol=1e-5)
    # read as i.i.d. noise (the offset ignored), the same batch is off-policy
    _, m0 = ppo_loss_terms(means, log_stds, jnp.zeros(N), batch,
                           dataclasses.replace(cfg, noise_rho=0.0))
    assert float(m0["approx_kl"]) > 0.1 and float(m0["clip_fraction"]) > 0.3


def test_ppo_loss_through_networks_and_grad():
    cfg = PPOConfig(actor_hidden=(8,), critic_hidden=(8,))
    nets = make_networks(cfg, {"actor": 3, "critic": 4}, 2)
    params = jax.jit(nets.init)(jax.random.PRNGKey(0))
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    n = 6
    batch = Batch(
        obs_actor=jax.random.normal(k[0], (n, 3)), obs_critic=jax.random.normal(k[1], (n, 4)),
        actions=jax.random.normal(k[2], (n, 2)), log_probs=-2.0 * jnp.ones(n),
        means=jnp.zeros((n, 2)), log_stds=jnp.zeros((n, 2)), values=jnp.zeros(n),
        returns=jnp.linspace(-1, 1, n), advantages=jax.random.normal(k[3], (n,)),
    )

    @jax.jit
    def both(params, batch):
        (loss, _), grads = jax.value_and_grad(ppo_loss, has_aux=True)(params, batch, nets, cfg)
        mean, log_std = nets.apply_actor(params.actor, batch.obs_actor)
        values = nets.apply_critic(params.critic, batch.obs_critic)
        return loss, ppo_loss_terms(mean, log_std, values, batch, cfg)[0], grads

    loss, ref, grads = both(params, batch)
    np.testing.assert_allclose(loss, ref, rtol=1e-6)
    chex.assert_trees_all_equal_shapes(grads, params)
    assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(grads))

    # AR(1) noise: on steps that follow on, the loss recomputes eps_{t-1} from the previous
    # observation and action under the params it differentiates; for the params that
    # collected the batch that is the stored eps (ratio 1, KL 0).
    rho = 0.9
    cfg_r = dataclasses.replace(cfg, noise_rho=rho)
    kr = jax.random.split(jax.random.PRNGKey(2), 3)
    prev_obs = jax.random.normal(kr[0], (n, 3))
    eps_prev = jax.random.normal(kr[1], (n, 2))
    fresh = jnp.asarray([1.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    mean_p, log_std_p = nets.apply_actor(params.actor, prev_obs)
    mean, log_std = nets.apply_actor(params.actor, batch.obs_actor)
    m_c, ls_c = ar1_conditional(mean, log_std, eps_prev, rho)
    actions = m_c + jnp.exp(ls_c) * jax.random.normal(kr[2], (n, 2))
    batch_r = batch.replace(
        actions=actions, log_probs=gaussian_log_prob(actions, m_c, ls_c), means=m_c,
        log_stds=ls_c, noise_prev=jnp.where(fresh[:, None] > 0, eps_prev, 0.0),
        noise_fresh=fresh, prev_obs_actor=prev_obs,
        prev_actions=mean_p + jnp.exp(log_std_p) * eps_prev,
    )
    _, m = jax.jit(lambda p, b: ppo_loss(p, b, nets, cfg_r))(params, batch_r)
    np.testing.assert_allclose(m["approx_kl"], 0.0, atol=1e-6)
    assert float(m["clip_fraction"]) == 0.0


# ----------------------------------------------------------------------------- normalizer
def test_normalizer_matches_numpy_over_merges():
    rng = np.random.default_rng(1)
    batches = [rng.normal(1000.0, 3.0, size=(n, 4)) * [1, 2, 0.1, 5] for n in (1, 7, 64, 300)]
    stats = norm.init(4)
    for b in batches:
        stats = norm.update(stats, jnp.asarray(b, jnp.float32))
    data = np.concatenate(batches)
    np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats.var, data.var(0), rtol=2e-3)
    assert float(stats.count) == len(data)
    x = jnp.asarray(data[:5], jnp.float32)
    np.testing.assert_allclose(norm.denormalize(stats, norm.normalize(stats, x)), x, rtol=1e-5)
    # Leading axes are all sample axes ([T, B, D] works) and scalar stats work too.
    s2 = norm.update(norm.init(4), jnp.asarray(data[:12].reshape(3, 4, 4), jnp.float32))
    np.testing.assert_allclose(s2.mean, data[:12].mean(0), rtol=1e-5)
    s0 = norm.update(norm.init(()), jnp.arange(10.0).reshape(2, 5))
    np.testing.assert_allclose([s0.mean, s0.var], [4.5, np.var(np.arange(10.0))], rtol=1e-6)
    assert norm.normalize(s0, jnp.array(100.0), clip=5.0) == 5.0


# ----------------------------------------------------------------------------- networks
def test_network_shapes():
    cfg = PPOConfig(actor_hidden=(16, 8), critic_hidden=(12,), init_log_std=-0.5)
    nets = make_networks(cfg, {"actor": 29, "critic": 59}, 6)
    params = jax.jit(nets.init)(jax.random.PRNGKey(0))

    @jax.jit
    def apply(params, xa, xc):
        return nets.apply_actor(params.actor, xa), nets.apply_critic(params.critic, xc)

    (mean, log_std), value = apply(params, jnp.ones((5, 29)), jnp.ones((5, 59)))
    chex.assert_shape([mean, log_std], (5, 6))
    np.testing.assert_allclose(log_std, -0.5)
    chex.assert_shape(value, (5,))
    (mean, log_std), value = apply(params, jnp.ones(29), jnp.ones(59))  # unbatched
    chex.assert_shape([mean, log_std], (6,))
    chex.assert_shape(value, ())
    chex.assert_shape(params.actor["params"]["MLP_0"]["Dense_0"]["kernel"], (29, 16))
    with pytest.raises(ValueError, match="activation"):
        make_networks(dataclasses.replace(cfg, activation="nope"), {"actor": 1, "critic": 1}, 1)


def test_log_std_floor_holds_in_training_and_in_the_export(tmp_path):
    """ppo.min_log_std floors the std the loss and the exported policy see; the collapsed
    parameter itself is kept (and the mean action does not depend on the floor)."""
    cfg = TrainConfig(ppo=PPOConfig(actor_hidden=(8,), critic_hidden=(8,), init_log_std=-3.5,
                                    min_log_std=-2.3))
    nets = make_networks(cfg.ppo, {"actor": 29, "critic": 59}, 6)
    params = nets.init(jax.random.PRNGKey(0))
    np.testing.assert_allclose(params.actor["params"]["log_std"], -3.5)
    _, log_std = nets.apply_actor(params.actor, jnp.ones((3, 29)))
    np.testing.assert_allclose(log_std, -2.3, rtol=1e-6)
    # the floor passes no gradient to a parameter below it
    def ent(p):
        return jnp.sum(nets.apply_actor(p, jnp.ones(29))[1])
    np.testing.assert_allclose(jax.grad(ent)(params.actor)["params"]["log_std"], 0.0)
    policy = make_policy(cfg.ppo, 6, params.actor, norm.init(29))
    save_policy(str(tmp_path / "p"), policy, cfg)
    loaded, _ = load_policy(str(tmp_path / "p"))
    np.testing.assert_allclose(loaded.distribution(jnp.ones(29))[1], -2.3, rtol=1e-6)
    unfloored = make_policy(dataclasses.replace(cfg.ppo, min_log_std=None), 6, params.actor,
                            norm.init(29))
    np.testing.assert_allclose(unfloored.distribution(jnp.ones(29))[1], -3.5)
    np.testing.assert_allclose(loaded.mean_action(jnp.ones(29)),
                               unfloored.mean_action(jnp.ones(29)))


# ----------------------------------------------------------------------------- policy
@pytest.fixture(scope="module")
def policy_and_cfg():
    cfg = TrainConfig(ppo=PPOConfig(actor_hidden=(16, 16), critic_hidden=(16,)))
    nets = make_networks(cfg.ppo, {"actor": 29, "critic": 59}, 6)
    params = jax.jit(nets.init)(jax.random.PRNGKey(3))
    stats = norm.update(norm.init(29), jax.random.normal(jax.random.PRNGKey(4), (50, 29)) * 3 + 1)
    return make_policy(cfg.ppo, 6, params.actor, stats), cfg


def test_policy_roundtrip(tmp_path, policy_and_cfg):
    policy, cfg = policy_and_cfg
    save_policy(str(tmp_path / "policy"), policy, cfg)
    loaded, saved_cfg = load_policy(str(tmp_path / "policy"), cfg, obs_size=29, action_size=6)
    assert saved_cfg == cfg
    chex.assert_trees_all_close(loaded, policy)
    obs = jax.random.normal(jax.random.PRNGKey(5), (7, 29))
    a = jax.jit(loaded.mean_action)(obs)
    chex.assert_shape(a, (7, 6))
    np.testing.assert_allclose(a, policy.mean_action(obs), rtol=1e-6)
    np.testing.assert_allclose(jax.vmap(loaded.mean_action)(obs), a, rtol=1e-5, atol=1e-6)
    chex.assert_shape(loaded.mean_action(obs[0]), (6,))
    s = loaded.sample_action(jax.random.PRNGKey(0), obs)
    chex.assert_shape(s, (7, 6))
    assert bool(jnp.all(jnp.abs(s) <= 1.0))


def test_policy_errors(tmp_path, policy_and_cfg):
    policy, cfg = policy_and_cfg
    path = str(tmp_path / "p")
    with pytest.raises(FileNotFoundError, match="policy.json"):
        load_policy(path)
    save_policy(path, policy, cfg)
    other = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, actor_hidden=(32, 32)))
    with pytest.raises(PolicyLoadError, match="ppo.actor_hidden"):
        load_policy(path, other)
    with pytest.raises(PolicyLoadError, match="action_size"):
        load_policy(path, action_size=4)
    # Arrays from another network than the metadata describes: named array and field.
    save_policy(str(tmp_path / "q"), make_policy(other.ppo, 6, *_actor_of(other)), other)
    os.replace(tmp_path / "q" / "arrays.npz", tmp_path / "p" / "arrays.npz")
    with pytest.raises(PolicyLoadError, match="actor_hidden"):
        load_policy(path)
    # Truncated / garbage files name the path.
    with open(os.path.join(path, "arrays.npz"), "wb") as f:
        f.write(b"not a zip file")
    with pytest.raises(PolicyLoadError, match=r"arrays\.npz"):
        load_policy(path)
    with open(os.path.join(path, "policy.json"), "w") as f:
        f.write('{"format": "dnpr-pol')
    with pytest.raises(PolicyLoadError, match=r"policy\.json"):
        load_policy(path)


def _actor_of(cfg):
    nets = make_networks(cfg.ppo, {"actor": 29, "critic": 59}, 6)
    return jax.jit(nets.init)(jax.random.PRNGKey(0)).actor, norm.init(29)
