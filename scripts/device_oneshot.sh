#!/usr/bin/env bash
# Everything in one GPU call of at most ~10 minutes (BUILD_NOTES "Training runs"): the sign
# search and throughput (scripts/device_conventions.sh, small budget), then a fresh run of
# configs/authors.yaml for what is left but ~2 minutes, then a deployment-mode evaluation
# of its policy on 1024 Table I objects (seed 24680, mean actions). Carry .whl.
#   scripts/device_oneshot.sh [LIMIT_S]      (default 590: the call's limit less a margin)
set -uo pipefail
limit=${1:-590}
bash scripts/device_conventions.sh 64 20
T=$((limit - SECONDS - 120)); echo "training for $T s"
[ $T -gt 120 ] || exit 0  # too short to learn anything: the search and throughput only
bash scripts/device_train.sh $T
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
timeout $((limit - SECONDS)) python3 -m dnpr eval --checkpoint runs/gpu/policy --n 1024 \
  --seed 24680 --batch 1024 --mean-only --ranges table1 \
  --json "$OUT/eval_table1_n1024_seed24680.json" 2>&1 | grep -v warp | tee "$OUT/eval.txt"
