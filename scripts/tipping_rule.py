"""How many Table I boxes does a slow tilt of the tray turn about a horizontal axis?

A box on a slowly tilted tray tips before it slides only if b / c < mu (half its extent
along the tilt over half its height; a 180-degree turn needs two tips, so mu > 1): the
rule of ``dnpr.targets.slow_tilt_turns``, which a CEM search confirmed for a tall box
(BUILD_NOTES "Feasibility"). Every other turn needs a dynamic motion: a swing that carries
the box over an edge, a flick, or a throw and a catch, as the paper's title says.

The paper's success test is looser than a full turn: the box must end within
arccos((r_Ori_th - 1) / 2) = 60 degrees of the target (``RewardConfig.axis_cos_threshold``
2.0) and rest on the tray (d_p < 0.1 m). So for a 90-degree target a tray held tilted by
90 - 60 = 30 degrees or more passes with the box on it unturned relative to the tray, if
the box neither slides (mu > tan 30 degrees) nor tips; the second column counts those
boxes (a tip would pass too: the first column). For a 180-degree target the tilt would
have to be 120 degrees, with the box on top.

Counts, over Table I objects drawn as training draws them (``EnvConfig``'s ranges), the
share that a slow tilt turns, and the share a held tilt passes: bounds on what a policy
that only tilts can reach, not on what the robot can do (impacts and the softness of MJX
contacts are ignored).

  python scripts/tipping_rule.py [--n 100000] [--seed 0]
"""

import argparse

import jax
import numpy as np

from dnpr import targets
from dnpr.config import EnvConfig
from dnpr.envs import sample_params


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = EnvConfig()
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.n)
    p = jax.device_get(jax.vmap(lambda k: sample_params(k, cfg))(keys))
    size, mu = np.asarray(p.size, np.float64), np.asarray(p.friction, np.float64)
    r = cfg.randomization
    print(f"{args.n} Table I objects (size {r.size} m, mu {r.friction}), seed {args.seed}")
    # the smallest error the test accepts -> the tilt a held box needs for a quarter turn
    max_err = np.degrees(np.arccos(cfg.reward.axis_cos_threshold))
    tilt = 90.0 - max_err
    print(f"success test: within {max_err:.0f} degrees of the target, so a held tilt of "
          f"{tilt:.0f} degrees passes a 90-degree target if mu > tan({tilt:.0f} deg) = "
          f"{np.tan(np.radians(tilt)):.3f}")
    print(f"{'target':>10} {'a slow tilt turns':>17} {'or a held tilt passes':>21}")
    for t in targets.TARGET_LIST:
        quarters = targets.horizontal_quarter_turns(t.name)
        if quarters == 0:
            print(f"{t.name:>10}   (vertical axis: the tray yaws it by friction)")
            continue
        turns = targets.slow_tilt_turns(size, mu, t.name)
        held = np.zeros_like(turns) if quarters == 2 else mu > np.tan(np.radians(tilt))
        print(f"{t.name:>10} {turns.mean():17.3f} {(turns | held).mean():21.3f}")


if __name__ == "__main__":
    main()
