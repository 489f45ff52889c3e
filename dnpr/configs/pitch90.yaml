# The shipped pitch specialist's recipe from scratch (the paper's Fig. 3 ablations start
# here, `env.reward.ablate=[...]`): the authors' config (their reward and curriculum,
# 96-step episodes, a_t = clip(a_{t-1} + 0.2 pi_t, -1, 1), their object ranges) on
# pitch-90 alone, at the q5 range the specialist kept ([1.178, 1.571] rad, where the arm's
# lifting joints turn the tray about its own Y). The run this follows reached 80% training
# success after 82M env steps (BUILD_NOTES "Training runs").
extends: authors.yaml
name: pitch90
env:
  randomization:
    q5: [1.1781, 1.5708]
    target_weights: [1, 0, 0, 0, 0, 0]
