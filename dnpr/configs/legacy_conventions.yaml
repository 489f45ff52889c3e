# The conventions the project ran before it took the authors' (BUILD_NOTES "Targets and
# frames"): the arm reaching along world -X (the paper's -X as they read it) at shoulder pan
# pi/2 (the DH base turned -90 degrees), the folded home pose, world-frame targets with the
# box starting aligned with the robot base. The shipped checkpoints/reorient policy was trained in these; with them and the
# Table III reward this is configs/gpu.yaml's run. Kept for comparison only.
name: legacy
seed: 0
num_envs: 8192
num_updates: 3000
updates_per_chunk: 10
checkpoint_every: 20
keep_checkpoints: 2
checkpoint_env_state: false
env:
  base_yaw: -1.5707963267948966
  home: [1.5707963267948966, -1.9, 2.0, -0.1, 0.0, 0.0]
  targets_frame: world
ppo:
  max_lr: 0.003
  gamma: 0.995
  horizon: 32
  num_epochs: 5
  num_minibatches: 8
