# The paper's scale (section III-A-6): 4096 envs, ~1000 updates of 64 steps (~262M env
# steps), Table III reward weights (the RewardConfig defaults), and the PPO settings of the
# authors' IsaacLab/rl_games draft of this task (shared/DESIGN.md): horizon 64, minibatch
# 16384 (262144 / 16), 5 epochs, lr 1e-3 adaptive on KL
# 0.008, gamma 0.995, lambda 0.95, clip 0.2, critic coef 2, grad norm 1, bounds loss 1e-3,
# MLP [1024, 512, 256, 128, 64] gelu.
name: paper
seed: 0
num_envs: 4096
num_updates: 1000
updates_per_chunk: 10
checkpoint_every: 50
keep_checkpoints: 3
ppo:
  actor_hidden: [1024, 512, 256, 128, 64]
  critic_hidden: [1024, 512, 256, 128, 64]
  activation: gelu
  learning_rate: 0.001
  lr_schedule: adaptive
  kl_threshold: 0.008
  gamma: 0.995
  gae_lambda: 0.95
  clip_eps: 0.2
  value_coef: 2.0
  entropy_coef: 0.0
  bounds_coef: 0.001
  max_grad_norm: 1.0
  horizon: 64
  num_epochs: 5
  num_minibatches: 16
