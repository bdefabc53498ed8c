#!/usr/bin/env bash
# Set up (idempotent: the locked environment of requirements.lock), then lint, format check and
# type check of everything that ships, and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
checked=(harness tasks dicart policies baselines tests scripts)
.venv/bin/ruff check "${checked[@]}"
.venv/bin/ruff format --check "${checked[@]}"
.venv/bin/mypy
.venv/bin/python -m pytest -q "$@"
