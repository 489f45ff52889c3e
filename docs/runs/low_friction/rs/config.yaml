name: authors
seed: 0
num_envs: 8192
num_updates: 3000
updates_per_chunk: 10
checkpoint_every: 20
keep_checkpoints: 2
checkpoint_env_state: false
reg_success_scale: true
reg_scale_min: 0.0
env:
  base_yaw: 3.141592653589793
  home:
  - 0.0
  - -0.7853981633974483
  - 1.5707963267948966
  - -0.7853981633974483
  - 0.0
  - 0.0
  targets_frame: tray
  ctrl_dt: 0.05
  substeps: 6
  episode_length: 96
  action_scale: 40.0
  max_jerk_step: 10.0
  hold_kp: 0.0
  hold_kd: 0.0
  action_delta: 0.2
  solver_iterations: 6
  ls_iterations: 6
  cone: pyramidal
  matmul_precision: highest
  contact_timeconst: 0.02
  plastic_speed: 0.5
  plastic_penetration: 0.002
  kp:
  - 6000.0
  - 6000.0
  - 6000.0
  - 6000.0
  - 6000.0
  - 6000.0
  kd:
  - 250.0
  - 250.0
  - 250.0
  - 250.0
  - 250.0
  - 250.0
  gravity_compensation: true
  drop_height: 1.0
  drop_below: 0.1
  randomization:
    size:
    - 0.05
    - 0.15
    mass:
    - 0.05
    - 0.5
    mass_distribution: uniform
    friction:
    - 0.1
    - 0.4
    restitution:
    - 0.0
    - 0.5
    q5:
    - 0.0
    - 0.3927
    yaw:
    - -0.52
    - 0.52
    placement_x:
    - -0.01
    - 0.05
    placement_y:
    - -0.065
    - 0.01
    target_weights:
    - 0.0
    - 0.0
    - 1.0
    - 0.0
    - 0.0
    - 0.0
    follow_success: 0.0
  reward:
    variant: authors
    signals: batch
    ablate: []
    live: 1.0
    ori: 1.0
    rot: 1.0
    pos: 1.0
    success: 50.0
    joint_pos: 1.0
    joint_vel: 0.1
    action: 1.0
    action_rate: 1.0
    touchdown: 0.0
    kernel_a: 10.0
    kernel_b: 2.0
    axis_cos_threshold: 0.5
    dist_threshold: 0.1
ppo:
  actor_hidden:
  - 512
  - 256
  - 128
  critic_hidden:
  - 512
  - 256
  - 128
  activation: elu
  init_log_std: 0.0
  min_log_std: null
  noise_rho: 0.0
  learning_rate: 0.001
  lr_schedule: adaptive
  kl_threshold: 0.008
  min_lr: 1.0e-06
  max_lr: 0.003
  gamma: 0.995
  gae_lambda: 0.95
  clip_eps: 0.2
  value_coef: 2.0
  entropy_coef: 0.0
  bounds_coef: 0.001
  bounds: 1.1
  max_grad_norm: 1.0
  horizon: 32
  num_epochs: 5
  num_minibatches: 8
  normalize_advantages: true
  normalize_values: true
