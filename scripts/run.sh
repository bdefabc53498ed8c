#!/usr/bin/env bash
# Set up (idempotent), then apeloop's main job with the shipped defaults: a closed-loop
# evaluation of the oracle estimator on both tasks (held-out test instances), then the report.
# Rerunning resumes: episodes already recorded are kept, none are repeated.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
EPISODES=${EPISODES:-20}
dirs=()
for task in OpenDrawer-v1 OpenLaptop-v1; do
  .venv/bin/apeloop eval --task "$task" --estimator oracle --episodes "$EPISODES" --workers 2 --out "runs/$task-oracle"
  dirs+=("runs/$task-oracle")
done
.venv/bin/apeloop report "${dirs[@]}" --out runs/report
