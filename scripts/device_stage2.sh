#!/usr/bin/env bash
# Stage 2 of the shipped run (BUILD_NOTES "Training runs"): continue runs/gpu (in place on a
# warm machine, else from .device_in/gpu_run.tgz, as scripts/device_train.sh --resume)
# with the object ranges widened from the authors' to the paper's Table I for SECONDS, then
# evaluate its policy in deployment mode on 4096 objects of each (a fresh seed, 24680; mean
# actions). Carry .whl (and .device_in on a cold machine).
#   scripts/device_stage2.sh SECONDS
set -uo pipefail
bash scripts/device_train.sh "$1" --resume "env.randomization.friction=[0.1, 1.0]" \
  "env.randomization.restitution=[0.0, 1.0]" env.randomization.mass_distribution=uniform
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
for r in table1 authors; do
  python3 -m dnpr eval --checkpoint runs/gpu/policy --n 4096 --seed 24680 --batch 4096 \
    --mean-only --ranges $r --json "$OUT/eval_${r}_n4096_seed24680.json" 2>&1 \
    | grep -v warp | tee -a "$OUT/eval.txt"
done
