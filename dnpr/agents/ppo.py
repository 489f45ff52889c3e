"""The PPO update as named steps: rollout -> GAE -> epochs x minibatches of Adam steps,
each a pure function of a ``Learner`` (what stays fixed) and explicit arrays over a
``TrainState`` pytree. ``dnpr.training.builder.make_train`` assembles them into the jitted
functions of a run.

Data parallelism: a 1-D ``Mesh`` named 'data' over the devices; the env batch axis (env
states, per-env counters, rollout data) is sharded, parameters/optimizer state replicated.
Every reduction is written as a global mean under ``jit``, so XLA inserts the all-reduces and
the gradient is the average over all devices' data; one device runs the very same program.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from dnpr.agents import normalization as norm
from dnpr.agents.gae import gae
from dnpr.agents.losses import Batch, ppo_loss
from dnpr.agents.networks import (
    Networks, Params, ar1_conditional, ar1_step, gaussian_log_prob, make_networks,
)
from dnpr.config import TrainConfig
from dnpr.envs.base import Signals


@struct.dataclass
class TrainState:
    """Everything a run needs to continue exactly (all leaves are arrays).

    env_state, episode_length [B] (steps so far), episode_return [B]: sharded over 'data'.
    key: raw uint32 PRNG key [2]; update: [] int32 updates done; signals: the reward's
    batch signals (``envs.base.Signals``) passed to ``env.step``, from the last rollout;
    lr: [] current learning rate.
    """

    params: Params
    opt_state: Any
    actor_stats: norm.RunningStats
    critic_stats: norm.RunningStats
    value_stats: norm.RunningStats
    env_state: Any
    episode_length: jax.Array
    episode_return: jax.Array
    key: jax.Array
    update: jax.Array
    signals: Signals
    lr: jax.Array


class Transition(NamedTuple):
    """One rollout step for all envs; leaves [B, ...] (stacked by the scan to [T, B, ...])."""

    obs_actor: jax.Array
    obs_critic: jax.Array
    action: jax.Array
    log_prob: jax.Array  # log-density of the action under (mean, log_std)
    mean: jax.Array  # the behaviour distribution (given noise.eps under AR(1) noise)
    log_std: jax.Array
    noise: Noise | None  # what the AR(1) noise of this step followed (None when i.i.d.)
    reward: jax.Array
    done: jax.Array
    terminated: jax.Array
    final_obs_critic: jax.Array
    episode_length: jax.Array  # length of the episode that ended here, else 0
    episode_return: jax.Array  # return of the episode that ended here, else 0
    metrics: dict


class Noise(NamedTuple):
    """AR(1) exploration noise going into a step, per env (``PPOConfig.noise_rho`` > 0).

    eps [B, A]: eps_{t-1}, N(0, 1) per component; fresh [B]: 1 where eps_{t-1} is a restart
    draw (rollout or episode start), 0 where it is the previous step's noise, in which case
    prev_obs [B, O_a] (raw) and prev_action [B, A] are that step's, so the loss can
    recompute eps_{t-1} = (a_{t-1} - mean(s_{t-1})) / std under the policy it optimizes."""

    eps: jax.Array
    fresh: jax.Array
    prev_obs: jax.Array
    prev_action: jax.Array


class RolloutCarry(NamedTuple):
    env_state: Any
    episode_length: jax.Array
    episode_return: jax.Array
    noise: Noise | None


class OptCarry(NamedTuple):
    params: Params
    opt_state: Any
    lr: jax.Array


def _set_lr(opt_state, lr):
    """opt_state = (clip state, InjectHyperparamsState): overwrite the Adam learning rate."""
    clip_state, adam_state = opt_state
    hyper = dict(adam_state.hyperparams, learning_rate=jnp.asarray(lr, jnp.float32))
    return (clip_state, adam_state._replace(hyperparams=hyper))


class Learner(NamedTuple):
    """What every step of an update reads and nothing changes while training: the config,
    the env (``dnpr.envs.base.TrainingEnv``), the networks, the optimizer and the device
    mesh. The steps below are functions of a Learner and explicit arrays."""

    cfg: TrainConfig
    env: Any
    networks: Networks
    tx: Any  # optax.GradientTransformation
    mesh: Mesh

    @property
    def n_samples(self) -> int:
        return self.cfg.num_envs * self.cfg.ppo.horizon


def learner(cfg: TrainConfig, env, mesh: Mesh) -> Learner:
    ppo = cfg.ppo
    tx = optax.chain(
        optax.clip_by_global_norm(ppo.max_grad_norm),
        optax.inject_hyperparams(optax.adam)(learning_rate=ppo.learning_rate),
    )
    return Learner(cfg, env, make_networks(ppo, env.observation_size, env.action_size), tx, mesh)


def shard(lrn: Learner, tree, axis: int = 0):
    """Constrain the env-batch axis of every leaf to the 'data' mesh axis."""
    spec = P(*([None] * axis + ["data"]))
    return jax.tree.map(
        lambda x: jax.lax.with_sharding_constraint(x, NamedSharding(lrn.mesh, spec)), tree
    )


def signals_of(lrn: Learner, metrics) -> Signals:
    """The reward's batch signals from a batch of env metrics: the env's own
    ``batch_signals`` where it has them (the authors' reward: rho and the mean episode
    step), else a penalty scale alone: the mean ``reg_signal`` (paper III-A-4) floored at
    ``reg_scale_min``, 1 without the signal or the option."""
    own = lrn.env.batch_signals(metrics)
    if own is not None:
        return jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), own)
    if not (lrn.cfg.reg_success_scale and "reg_signal" in metrics):
        return Signals(jnp.ones((), jnp.float32))
    reg = jnp.maximum(jnp.mean(metrics["reg_signal"]), lrn.cfg.reg_scale_min)
    return Signals(jnp.asarray(reg, jnp.float32))


def init_state(lrn: Learner, key: jax.Array) -> TrainState:
    """A fresh run: initial networks, optimizer, statistics and a reset of every env."""
    ppo, B = lrn.cfg.ppo, lrn.cfg.num_envs
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    k_net, k_env, k_train = jax.random.split(key, 3)
    params = lrn.networks.init(k_net)
    env_state = shard(lrn, jax.vmap(lrn.env.reset)(jax.random.split(k_env, B)))
    # Start the signals from the env's own at reset (0, or the floor, until it succeeds).
    return TrainState(
        params=params,
        opt_state=_set_lr(lrn.tx.init(params), ppo.learning_rate),
        actor_stats=norm.init(lrn.networks.obs_size["actor"]),
        critic_stats=norm.init(lrn.networks.obs_size["critic"]),
        value_stats=norm.init(()),
        env_state=env_state,
        episode_length=shard(lrn, jnp.zeros((B,), jnp.int32)),
        episode_return=shard(lrn, jnp.zeros((B,), jnp.float32)),
        key=k_train,
        update=jnp.zeros((), jnp.int32),
        signals=signals_of(lrn, env_state.metrics),
        lr=jnp.asarray(ppo.learning_rate, jnp.float32),
    )


def fresh_noise(lrn: Learner, key) -> Noise:
    """An AR(1) restart: a stationary draw eps_{-1} ~ N(0, 1), no previous step."""
    B, A = lrn.cfg.num_envs, lrn.env.action_size
    return Noise(jax.random.normal(key, (B, A)), jnp.ones((B,), jnp.float32),
                 jnp.zeros((B, lrn.networks.obs_size["actor"]), jnp.float32),
                 jnp.zeros((B, A), jnp.float32))


def rollout_step(lrn: Learner, ts: TrainState, carry: RolloutCarry, k):
    """One step of all envs under the current policy -> (next carry, its Transition)."""
    rho = lrn.cfg.ppo.noise_rho
    obs = carry.env_state.obs
    obs_a = norm.normalize(ts.actor_stats, obs["actor"], clip=norm.OBS_CLIP)
    mean, log_std = lrn.networks.apply_actor(ts.params.actor, obs_a)
    prev = carry.noise
    if rho > 0.0:
        k, k_restart = jax.random.split(k)
        eps = ar1_step(prev.eps, jax.random.normal(k, mean.shape), rho)
        mean_b, log_std_b = ar1_conditional(mean, log_std, prev.eps, rho)
    else:
        eps, mean_b, log_std_b = jax.random.normal(k, mean.shape), mean, log_std
    action = mean + jnp.exp(log_std) * eps
    nxt = shard(lrn, jax.vmap(lrn.env.step, in_axes=(0, 0, None))(carry.env_state, action,
                                                                 ts.signals))
    done = nxt.done.astype(jnp.float32)
    length = carry.episode_length + 1
    ret = carry.episode_return + nxt.reward
    trans = Transition(
        obs_actor=obs["actor"], obs_critic=obs["critic"], action=action,
        log_prob=gaussian_log_prob(action, mean_b, log_std_b), mean=mean_b, log_std=log_std_b,
        noise=prev, reward=nxt.reward.astype(jnp.float32), done=done,
        terminated=nxt.info["terminated"].astype(jnp.float32),
        final_obs_critic=nxt.info["final_obs"]["critic"],
        episode_length=jnp.where(done > 0, length, 0),
        episode_return=jnp.where(done > 0, ret, 0.0),
        metrics=nxt.metrics,
    )
    noise = None
    if rho > 0.0:  # the next step follows this one, or restarts with its episode
        cont = Noise(eps, jnp.zeros_like(done), obs["actor"], action)
        noise = shard(lrn, jax.tree.map(
            lambda r, c: jnp.where(jnp.reshape(done, (-1,) + (1,) * (r.ndim - 1)) > 0, r, c),
            fresh_noise(lrn, k_restart), cont))
    new = RolloutCarry(nxt, jnp.where(done > 0, 0, length), jnp.where(done > 0, 0.0, ret), noise)
    return new, trans


def rollout(lrn: Learner, ts: TrainState, key: jax.Array) -> tuple[RolloutCarry, Transition]:
    """``ppo.horizon`` steps of all envs. Exploration noise: i.i.d. N(0, 1) (rho 0), or
    AR(1) with correlation rho, restarted from a fresh stationary draw at each rollout and
    episode start (so it needs no place in the train state); rho 0 draws exactly as before."""
    noise = None
    if lrn.cfg.ppo.noise_rho > 0.0:
        key, k_noise = jax.random.split(key)
        noise = shard(lrn, fresh_noise(lrn, k_noise))
    carry = RolloutCarry(ts.env_state, ts.episode_length, ts.episode_return, noise)
    step = functools.partial(rollout_step, lrn, ts)
    return jax.lax.scan(step, carry, jax.random.split(key, lrn.cfg.ppo.horizon))


def value(lrn: Learner, ts: TrainState, obs_critic: jax.Array) -> jax.Array:
    """Critic in real (denormalized) units; [..., O_c] -> [...]."""
    v = lrn.networks.apply_critic(
        ts.params.critic, norm.normalize(ts.critic_stats, obs_critic, clip=norm.OBS_CLIP)
    )
    return norm.denormalize(ts.value_stats, v) if lrn.cfg.ppo.normalize_values else v


def training_batch(lrn: Learner, ts: TrainState, carry: RolloutCarry, traj: Transition):
    """GAE over the rollout -> (the flat Batch the epochs optimize on, the value stats
    after this rollout's returns)."""
    ppo = lrn.cfg.ppo
    # Values: V(s_t), V(final_obs_t) and V(s_T) for the bootstrap, in real units.
    values = value(lrn, ts, traj.obs_critic)
    final_values = value(lrn, ts, traj.final_obs_critic)
    last_value = value(lrn, ts, carry.env_state.obs["critic"])
    following = jnp.concatenate([values[1:], last_value[None]], axis=0)
    next_values = jnp.where(traj.done > 0, final_values, following)
    adv, returns = gae(traj.reward, values, next_values, traj.terminated, traj.done,
                       ppo.gamma, ppo.gae_lambda)
    value_stats, to_n = ts.value_stats, lambda v: v
    if ppo.normalize_values:
        value_stats = norm.update(ts.value_stats, returns)
        to_n = lambda v: norm.normalize(value_stats, v)  # noqa: E731
    obs_n = lambda stats, x: norm.normalize(stats, x, clip=norm.OBS_CLIP)  # noqa: E731
    # [T, B, ...] -> [B*T, ...]: env-major, so the sharded env axis stays contiguous.
    flat = lambda x: jnp.swapaxes(x, 0, 1).reshape((lrn.n_samples,) + x.shape[2:])  # noqa: E731
    batch = jax.tree.map(flat, Batch(
        obs_actor=obs_n(ts.actor_stats, traj.obs_actor),
        obs_critic=obs_n(ts.critic_stats, traj.obs_critic),
        actions=traj.action, log_probs=traj.log_prob, means=traj.mean,
        log_stds=traj.log_std, values=to_n(values), returns=to_n(returns), advantages=adv,
        **({} if traj.noise is None else dict(
            noise_prev=traj.noise.eps, noise_fresh=traj.noise.fresh,
            prev_obs_actor=obs_n(ts.actor_stats, traj.noise.prev_obs),
            prev_actions=traj.noise.prev_action)),
    ))
    return batch, value_stats


def minibatch_step(lrn: Learner, carry: OptCarry, mb: Batch):
    """One Adam step on one minibatch (and, with the adaptive schedule, the lr's move)."""
    ppo = lrn.cfg.ppo
    grad_fn = jax.value_and_grad(ppo_loss, has_aux=True)
    (_, metrics), grads = grad_fn(carry.params, mb, lrn.networks, ppo)
    opt_state = _set_lr(carry.opt_state, carry.lr)
    updates, opt_state = lrn.tx.update(grads, opt_state, carry.params)
    params = optax.apply_updates(carry.params, updates)
    lr = carry.lr
    if ppo.lr_schedule == "adaptive":  # RL-Games: steer the lr to keep KL near target
        kl = metrics["approx_kl"]
        lr = jnp.where(kl > 2.0 * ppo.kl_threshold, jnp.maximum(lr / 1.5, ppo.min_lr), lr)
        lr = jnp.where(kl < 0.5 * ppo.kl_threshold, jnp.minimum(lr * 1.5, ppo.max_lr), lr)
    return OptCarry(params, opt_state, lr), metrics


def epoch(lrn: Learner, batch: Batch, carry: OptCarry, key: jax.Array):
    """One pass over the batch in ``ppo.num_minibatches`` shuffled minibatches."""
    n_mb = lrn.cfg.ppo.num_minibatches
    mb_size = lrn.n_samples // n_mb
    perm = jax.random.permutation(key, lrn.n_samples)
    mbs = jax.tree.map(lambda x: x[perm].reshape((n_mb, mb_size) + x.shape[1:]), batch)
    if mb_size % lrn.mesh.size == 0:  # keep each minibatch spread over the devices
        mbs = shard(lrn, mbs, axis=1)
    return jax.lax.scan(functools.partial(minibatch_step, lrn), carry, mbs)


def learning_rate(lrn: Learner, ts: TrainState) -> jax.Array:
    """This update's starting lr: linear decay, fixed, or the adaptive one carried on."""
    ppo = lrn.cfg.ppo
    if ppo.lr_schedule == "linear":
        return ppo.learning_rate * (1.0 - ts.update.astype(jnp.float32) / lrn.cfg.num_updates)
    if ppo.lr_schedule == "fixed":
        return jnp.asarray(ppo.learning_rate, jnp.float32)
    return ts.lr


def update_metrics(lrn: Learner, ts: TrainState, traj: Transition, loss_metrics: dict,
                   lr: jax.Array, value_stats) -> dict:
    """One update's scalar metrics: the losses (mean over epochs and minibatches), the env's
    metrics, episode success and length (per episode group where the env has them), the
    reward signals the rollout used and the value statistics."""
    n_done = jnp.sum(traj.done)
    mean_or_nan = lambda total: jnp.where(n_done > 0, total / jnp.maximum(n_done, 1.0), jnp.nan)
    metrics = {k: jnp.mean(v) for k, v in loss_metrics.items()}
    metrics.update({f"env/{k}": jnp.mean(v.astype(jnp.float32)) for k, v in traj.metrics.items()
                    if k != "group"})
    if "is_success" in traj.metrics:
        # the paper's success rate: episodes that end (time out) in the success condition
        ok = traj.done * (1.0 - traj.terminated) * traj.metrics["is_success"]
        metrics["episode_success"] = mean_or_nan(jnp.sum(ok.astype(jnp.float32)))
        # per episode group (the env's targets): success and length of the episodes that
        # ended in this update, NaN where none of the group ended
        groups = lrn.env.episode_groups if "group" in traj.metrics else ()
        for i, name in enumerate(groups):
            m = traj.done * (traj.metrics["group"] == i)
            n = jnp.sum(m)
            per = lambda x: jnp.where(n > 0, jnp.sum(x * m) / jnp.maximum(n, 1.0), jnp.nan)
            metrics[f"success/{name}"] = per(ok.astype(jnp.float32))
            metrics[f"length/{name}"] = per(traj.episode_length.astype(jnp.float32))
            metrics[f"share/{name}"] = mean_or_nan(n)
    metrics.update(
        lr=lr, reward=jnp.mean(traj.reward), done_rate=jnp.mean(traj.done),
        terminated_rate=jnp.mean(traj.terminated),
        episode_length=mean_or_nan(jnp.sum(traj.episode_length.astype(jnp.float32))),
        episode_return=mean_or_nan(jnp.sum(traj.episode_return)),
        episodes=n_done,
        **_signal_metrics(ts.signals, lrn.env.batch_signal_names),
        value_mean=value_stats.mean, value_std=jnp.sqrt(value_stats.var),
    )
    return metrics


def update(lrn: Learner, ts: TrainState, _=None) -> tuple[TrainState, dict]:
    """One PPO update: rollout, GAE, ``ppo.num_epochs`` epochs of minibatch steps, metrics."""
    key, k_roll, k_epochs = jax.random.split(ts.key, 3)
    carry, traj = rollout(lrn, ts, k_roll)
    batch, value_stats = training_batch(lrn, ts, carry, traj)
    opt, loss_metrics = jax.lax.scan(
        functools.partial(epoch, lrn, batch),
        OptCarry(ts.params, ts.opt_state, learning_rate(lrn, ts)),
        jax.random.split(k_epochs, lrn.cfg.ppo.num_epochs),
    )
    metrics = update_metrics(lrn, ts, traj, loss_metrics, opt.lr, value_stats)
    # Observation stats move only after the epochs, so the policy that collected the
    # data and the one optimized start identical (PPO ratio exactly 1 at the first step).
    new = ts.replace(
        params=opt.params, opt_state=opt.opt_state,
        actor_stats=norm.update(ts.actor_stats, traj.obs_actor),
        critic_stats=norm.update(ts.critic_stats, traj.obs_critic),
        value_stats=value_stats, env_state=carry.env_state,
        episode_length=carry.episode_length, episode_return=carry.episode_return,
        key=key, update=ts.update + 1, signals=signals_of(lrn, traj.metrics), lr=opt.lr,
    )
    return new, metrics


def _signal_metrics(signals: Signals, names) -> dict:
    """The reward's batch signals as scalar metrics: ``reg_scale`` for a penalty scale
    alone, else one per name (``batch_signal_names``; per-target ones: their mean over
    the targets)."""
    if signals.mean_step is None:
        return {"reg_scale": signals.scale}
    return {f"signal/{n}": jnp.mean(v) for n, v in zip(names, signals)}
