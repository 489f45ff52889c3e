# The task as the authors' code ran it (shared/reference/authors-implementation.md) on this
# project's GPU scale: their reward and curriculum (env.reward.variant: authors), 96-step
# episodes, a_t = clip(a_{t-1} + 0.2 pi_t, -1, 1), the box-below-the-tray termination, and
# their narrower object ranges (friction U(0.3, 1), restitution U(0, 0.5), mass log-uniform).
# Frames, home and tray-relative targets are the defaults. The shipped specialists started
# here, then widened the ranges with --resume overrides (BUILD_NOTES "Training runs").
name: authors
seed: 0
num_envs: 8192
num_updates: 3000
updates_per_chunk: 10
checkpoint_every: 20
keep_checkpoints: 2
checkpoint_env_state: false
env:
  episode_length: 96
  action_delta: 0.2
  drop_below: 0.1
  randomization:
    mass_distribution: log_uniform
    friction: [0.3, 1.0]
    restitution: [0.0, 0.5]
  reward:
    variant: authors
ppo:
  activation: elu
  max_lr: 0.003
  gamma: 0.995
  gae_lambda: 0.95
  horizon: 32
  num_epochs: 5
  num_minibatches: 8
