#!/usr/bin/env bash
# Set up (idempotent), then lint, format check, type check and the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check harness tasks dicart policies tests
.venv/bin/ruff format --check harness tasks dicart policies tests
.venv/bin/mypy
.venv/bin/python -m pytest -q "$@"
