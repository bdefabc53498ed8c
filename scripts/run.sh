#!/usr/bin/env bash
# Set up (idempotent), then apeloop's main job with the shipped defaults: a closed-loop
# evaluation of the oracle estimator on both tasks (held-out test instances), results in runs/.
# Rerunning resumes: episodes already recorded are kept, none are repeated.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
EPISODES=${EPISODES:-20}
for task in OpenDrawer-v1 OpenLaptop-v1; do
  .venv/bin/apeloop eval --task "$task" --estimator oracle --episodes "$EPISODES" --out "runs/$task-oracle"
done
