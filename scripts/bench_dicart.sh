#!/usr/bin/env bash
# DICArt benchmark: the numbers the project reports for its estimator.
#   - closed loop on both tasks, 100 held-out test episodes (seed 0), the same seeds for
#     oracle, dicart (flow reverse, coupling on) and the ablations reverse=vanilla, coupling=off;
#   - pose accuracy beside the paper's ArtImage numbers (apeloop accuracy);
#   - paired comparisons and the report;
#   - estimate latency at 100 reverse steps, one hypothesis, and its share of an episode.
# Resumable like every apeloop eval; EPISODES=N for a shorter run. Results under runs/bench-dicart.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
EPISODES=${EPISODES:-100}
OUT=${OUT:-runs/bench-dicart}
mkdir -p "$OUT"
dirs=()
for task in OpenDrawer-v1 OpenLaptop-v1; do
  for estimator in oracle dicart dicart:reverse=vanilla dicart:coupling=off; do
    name="$task-${estimator//[:=,]/-}"
    .venv/bin/apeloop eval --task "$task" --estimator "$estimator" --episodes "$EPISODES" --workers 2 --out "$OUT/$name"
    dirs+=("$OUT/$name")
  done
  .venv/bin/apeloop compare "${dirs[@]: -4}" --json "$OUT/compare-$task.json" | tee "$OUT/compare-$task.md"
done
.venv/bin/apeloop accuracy "$OUT"/*-dicart* --json "$OUT/accuracy.json" | tee "$OUT/accuracy.md"
.venv/bin/apeloop report "${dirs[@]}" --out "$OUT/report"
for category in drawer laptop; do
  .venv/bin/apeloop bench-dicart --category "$category" --steps 100 --hypotheses 1 --repeats 20 --episodes 10 \
    --json "$OUT/latency-$category.json"
done
