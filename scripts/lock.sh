#!/usr/bin/env bash
# Move requirements.lock on purpose: re-resolve every package from scratch (--upgrade: the old lock is
# no preference; pyproject.toml's ranges, all extras,
# scripts/lock-pins.txt) for CPython 3.11 on Linux x86-64, install the new lock, rerun the
# reference episodes and DICArt's reference estimates, say how far they moved, then run the suite.
#
#   bash scripts/lock.sh                          # resolve what the registry serves today
#   LOCK_DATE=2026-12-14T07:00:00Z bash scripts/lock.sh   # resolve as the registry stood then
#   LOCK_KEEP_REFERENCES=1 bash scripts/lock.sh   # compare only: leave the committed references as they are
#
# What it prints (versions that moved; per field, the largest difference of the reference records;
# outcomes that changed) belongs in the commit that moves the lock and in CHANGELOG.md's entry.
# The lock is written with uv (`uv pip compile --generate-hashes`), itself a locked package of .venv;
# set-up installs it with pip (`--require-hashes --no-deps`).
set -euo pipefail
cd "$(dirname "$0")/.."
log() { printf '[lock] %s\n' "$*" >&2; }

bash scripts/setup.sh
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp requirements.lock "$work/old.lock"

args=(pip compile pyproject.toml --all-extras --generate-hashes --python-version 3.11
      --python-platform x86_64-manylinux_2_28 -c scripts/lock-pins.txt
      --upgrade --custom-compile-command "bash scripts/lock.sh" -o requirements.lock -q)
# The CPU build of torch lies where pip finds links on this kind of machine; uv is told so.
for links in $(printf '%s\n' ${PIP_FIND_LINKS:-} $(.venv/bin/python -m pip config get global.find-links 2>/dev/null || true) | sort -u); do
  [ -d "$links" ] && args+=(--find-links "$links")
done
[ -n "${LOCK_DATE:-}" ] && args+=(--exclude-newer "$LOCK_DATE")
log "resolving: uv ${args[*]}"
.venv/bin/uv "${args[@]}"

log "versions that moved:"
.venv/bin/python - "$work/old.lock" requirements.lock <<'EOF'
import runpy, sys
lc = runpy.run_path("scripts/lockcheck.py")
old, new = lc["read_lock"](__import__("pathlib").Path(sys.argv[1])), lc["read_lock"](__import__("pathlib").Path(sys.argv[2]))
moved = [f"  {n}: {old.get(n, '-')} -> {new.get(n, '-')}" for n in sorted(set(old) | set(new)) if old.get(n) != new.get(n)]
print("\n".join(moved) if moved else "  none")
EOF
if cmp -s "$work/old.lock" requirements.lock; then
  log "requirements.lock unchanged"; exit 0
fi

bash scripts/setup.sh

log "rerunning the reference episodes and estimates under the new lock"
cp tests/fixtures/reference/records.jsonl.gz "$work/records.old.jsonl.gz"
cp tests/dicart/fixtures/estimates_reference.json "$work/estimates.old.json"
.venv/bin/python tests/fixtures/reference/regenerate.py >/dev/null
.venv/bin/python tests/dicart/fixtures/regenerate_estimates.py >/dev/null
.venv/bin/python tests/fixtures/reference/compare.py \
  "$work/records.old.jsonl.gz" tests/fixtures/reference/records.jsonl.gz \
  "$work/estimates.old.json" tests/dicart/fixtures/estimates_reference.json
if [ -n "${LOCK_KEEP_REFERENCES:-}" ]; then
  cp "$work/records.old.jsonl.gz" tests/fixtures/reference/records.jsonl.gz
  cp "$work/estimates.old.json" tests/dicart/fixtures/estimates_reference.json
  log "references kept as committed (LOCK_KEEP_REFERENCES)"
fi

log "running the suite under the new lock"
bash scripts/test.sh
log "done: commit requirements.lock (and the references, if they moved) with a CHANGELOG.md entry"
