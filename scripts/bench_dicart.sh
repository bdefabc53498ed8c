#!/usr/bin/env bash
# DICArt benchmark: the numbers the project reports for its estimator.
#   - closed loop, 100 held-out test episodes (seed 0) per task, the same seeds for oracle (the
#     ceiling), mean-pose (the floor), dicart (flow reverse with routing, coupling on) and the
#     ablations reverse=commit (the paper's equations as written: argmax commitment),
#     reverse=vanilla (D3PM) and coupling=off;
#   - pose accuracy beside the paper's ArtImage numbers (apeloop accuracy);
#   - paired comparisons per task and the report;
#   - estimate latency at the default reverse steps (5) and at 100, one hypothesis, and its share of an
#     episode (scripts/bench_dicart_curve.sh draws the whole curve).
# Resumable like every apeloop eval. Environment: EPISODES (100), CATEGORIES (drawer laptop),
# WORKERS (2), OUT (runs/bench-dicart).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
EPISODES=${EPISODES:-100}
CATEGORIES=${CATEGORIES:-"drawer laptop"}
WORKERS=${WORKERS:-2}
OUT=${OUT:-runs/bench-dicart}
mkdir -p "$OUT"
for category in $CATEGORIES; do
  task=$(.venv/bin/apeloop list categories | awk -v c="$category" '$1 == c {print $2}')
  [ -n "$task" ] || { echo "unknown category $category" >&2; exit 2; }
  dirs=()
  for estimator in oracle mean-pose dicart dicart:reverse=commit dicart:reverse=vanilla dicart:coupling=off; do
    name="$task-${estimator//[:=,]/-}"
    .venv/bin/apeloop eval --task "$task" --estimator "$estimator" --episodes "$EPISODES" --workers "$WORKERS" \
      --out "$OUT/$name"
    dirs+=("$OUT/$name")
  done
  .venv/bin/apeloop compare "${dirs[@]}" --json "$OUT/compare-$task.json" | tee "$OUT/compare-$task.md"
  for steps in 5 100; do
    .venv/bin/apeloop bench-dicart --category "$category" --steps "$steps" --hypotheses 1 --repeats 20 --episodes 20 \
      --threads "$WORKERS" --json "$OUT/latency-$category-$steps.json"
  done
done
.venv/bin/apeloop accuracy "$OUT"/*-dicart* "$OUT"/*-mean-pose --json "$OUT/accuracy.json" | tee "$OUT/accuracy.md"
.venv/bin/apeloop report "$OUT"/*-v2-* --out "$OUT/report"
