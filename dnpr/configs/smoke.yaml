# A CPU smoke run of the real env: a few tiny PPO updates (80 s on 2 cores, most of
# it MJX compilation).
name: smoke
seed: 0
num_envs: 8
num_updates: 4
updates_per_chunk: 2
checkpoint_every: 2
keep_checkpoints: 2
ppo:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  horizon: 8
  num_epochs: 2
  num_minibatches: 2
