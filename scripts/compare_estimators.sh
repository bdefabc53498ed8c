#!/usr/bin/env bash
# The closed-loop comparison of every estimator apeloop ships, per task, on the same held-out
# seeds, with clean depth and with --depth-noise realistic:
#   oracle (the ceiling), noisy oracles (5 deg; 2 cm), dummy, mean-pose (the floor), dicart and
#   its ablations (reverse=commit, reverse=vanilla, coupling=off; hypotheses=8, as many samples as
#   genpose's default), ancsh and ancsh:variant=npcs,
#   genpose (DICArt's continuous twin), genpose:sampler=sde and genpose:samples=1,keep=1 (one
#   candidate, as dicart's one hypothesis);
# then, per task and noise setting, the paired comparisons (apeloop compare: exact McNemar of every
# run against the oracle and against dicart, and the rank correlation between error and success
# across all of them), the accuracy table, and one report with the tolerance sweep's predicted
# success beside each estimator's measured success.
# Resumable like every apeloop eval. Environment: EPISODES (100), SWEEP_EPISODES (20), TASKS
# (OpenDrawer-v2 OpenLaptop-v2), NOISES (none realistic), WORKERS (2), OUT (runs/compare).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
EPISODES=${EPISODES:-100}
SWEEP_EPISODES=${SWEEP_EPISODES:-20}
TASKS=${TASKS:-"OpenDrawer-v2 OpenLaptop-v2"}
NOISES=${NOISES:-"none realistic"}
WORKERS=${WORKERS:-2}
OUT=${OUT:-runs/compare}
ESTIMATORS=(oracle "noisy-oracle:rot_deg=5" "noisy-oracle:trans_m=0.02" dummy mean-pose dicart
  dicart:reverse=commit dicart:reverse=vanilla dicart:coupling=off dicart:hypotheses=8 ancsh ancsh:variant=npcs
  genpose genpose:sampler=sde genpose:samples=1,keep=1)
mkdir -p "$OUT"
# shellcheck disable=SC2086  # TASKS is a list
.venv/bin/apeloop sweep --task $TASKS --episodes "$SWEEP_EPISODES" --workers "$WORKERS" --out "$OUT/sweep"
all=()
for noise in $NOISES; do
  runs=()
  learned=()
  for task in $TASKS; do
    dirs=()
    for estimator in "${ESTIMATORS[@]}"; do
      dir="$OUT/$noise/$task-${estimator//[:=,]/-}"
      .venv/bin/apeloop eval --task "$task" --estimator "$estimator" --depth-noise "$noise" \
        --episodes "$EPISODES" --workers "$WORKERS" --quiet --out "$dir"
      dirs+=("$dir")
      [[ $estimator == dicart* || $estimator == ancsh* || $estimator == genpose* ]] && learned+=("$dir")
    done
    dicart="$OUT/$noise/$task-dicart"
    .venv/bin/apeloop compare "${dirs[@]}" --json "$OUT/$noise/compare-$task-vs-oracle.json" \
      | tee "$OUT/$noise/compare-$task-vs-oracle.md"
    others=()
    for d in "${dirs[@]}"; do [ "$d" = "$dicart" ] || others+=("$d"); done
    .venv/bin/apeloop compare "$dicart" "${others[@]}" --json "$OUT/$noise/compare-$task-vs-dicart.json" \
      | tee "$OUT/$noise/compare-$task-vs-dicart.md"
    runs+=("${dirs[@]}")
  done
  # the learned estimators' errors, each beside the paper's row of its method
  .venv/bin/apeloop accuracy "${learned[@]}" --json "$OUT/$noise/accuracy.json" | tee "$OUT/$noise/accuracy.md"
  .venv/bin/apeloop report "${runs[@]}" "$OUT/sweep" --out "$OUT/$noise/report"
  all+=("${runs[@]}")
done
echo "wrote $OUT/<noise>/report/report.md, compare-*.md and accuracy.md for ${#all[@]} runs"
