#!/usr/bin/env bash
# Set up (idempotent), then run apeloop's main job with the shipped defaults.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/apeloop demo --out runs/demo "$@"
