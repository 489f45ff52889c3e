# The GPU training run behind the shipped policy (one H100): more envs and shorter
# horizons than the paper for throughput; env states are not checkpointed (12 KB per env
# would make a 100+ MB checkpoint), so a resumed run restarts its episodes.
name: gpu
seed: 0
num_envs: 8192
num_updates: 3000
updates_per_chunk: 10
checkpoint_every: 20
keep_checkpoints: 2
checkpoint_env_state: false
ppo:
  actor_hidden: [512, 256, 128]
  critic_hidden: [512, 256, 128]
  activation: elu
  learning_rate: 0.001
  lr_schedule: adaptive
  kl_threshold: 0.008
  max_lr: 0.003  # as in the one stable run (the NaN run at 1e-2 had another cause: BUILD_NOTES)
  gamma: 0.995  # the authors' draft; 100-step episodes
  gae_lambda: 0.95
  horizon: 32
  num_epochs: 5
  num_minibatches: 8  # 32768 per minibatch, 40 gradient steps per update
