#!/usr/bin/env bash
# DICArt's speed/accuracy curve over its reverse steps, and the continuous twin's over its sampler
# levels, on the same seeds (apeloop curve; every point an apeloop eval run, resumable):
#   1. procedural val split, VAL_EPISODES per point: where the shipped default is chosen;
#   2. procedural test split, EPISODES per point, DICArt and the twin;
#   3. the real-val objects of a collection split by `apeloop asset split` (REAL=DIR), EPISODES;
#   4. the trace of the reverse process (apeloop bench-dicart --trace) on 20 val observations.
# Environment: EPISODES (100), VAL_EPISODES (50), WORKERS (2), OUT (runs/bench-dicart-curve),
# STEPS (1,2,3,5,10,20,50,100), REAL_STEPS (1,5,20,100), REAL (none: step 3 is skipped).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
EPISODES=${EPISODES:-100}
VAL_EPISODES=${VAL_EPISODES:-50}
WORKERS=${WORKERS:-2}
OUT=${OUT:-runs/bench-dicart-curve}
STEPS=${STEPS:-1,2,3,5,10,20,50,100}
REAL_STEPS=${REAL_STEPS:-1,5,20,100}
A=.venv/bin/apeloop
tasks="OpenDrawer-v2 OpenLaptop-v2"
curve() { $A curve --reference steps=100 --workers "$WORKERS" "$@"; }
curve --task $tasks --estimator dicart --vary steps="$STEPS" --split val --episodes "$VAL_EPISODES" --out "$OUT/dicart-val"
curve --task $tasks --estimator dicart --vary steps="$STEPS" --split test --episodes "$EPISODES" --out "$OUT/dicart-test"
if [ -n "${REAL:-}" ]; then
  for category in drawer laptop; do
    task=$($A list categories | awk -v c="$category" '$1 == c {print $2}')
    $A asset import "$REAL/real-val/$category" > /dev/null || true  # a refused object is named by eval
    curve --task "$task" --estimator dicart --vary steps="$REAL_STEPS" --asset "$REAL/real-val/$category" \
      --episodes "$EPISODES" --out "$OUT/dicart-real-val"
  done
fi
$A curve --task $tasks --estimator genpose --vary steps=2,4,8,18 --reference steps=18 --split test \
  --episodes "$EPISODES" --workers "$WORKERS" --out "$OUT/genpose-test"
for category in drawer laptop; do
  $A bench-dicart --category "$category" --trace --observations 20 --trace-steps 5 100 \
    --json "$OUT/trace-$category.json" --plot "$OUT/trace-$category.png" | tee "$OUT/trace-$category.md"
done
