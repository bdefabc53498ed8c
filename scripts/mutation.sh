#!/usr/bin/env bash
# Mutation testing of the measuring core with mutmut 3: do the fast tests catch bugs?
#
#   bash scripts/mutation.sh              # a fresh run; prints "mutation score: K/N killed" and the survivors
#   bash scripts/mutation.sh --report     # only print the score and survivors of the last run (mutants/)
#   MUTATION_KEEP=1 bash scripts/mutation.sh   # reuse mutants/ (mutmut retests only what changed)
#
# What is mutated and which tests run is configured in [tool.mutmut] of pyproject.toml: the pose
# errors and statistics (harness/metrics/), the gate and the paired comparison, spec parsing and the
# registry, the run summary and the episode records, the episode loop and the factory, depth-to-points,
# the success rules, placement, noise, sizing and splits (tasks/), the handle finder and the failure
# classification (policies/), and DICArt's tokenizer, diffusion and kinematics (dicart/model/). Only
# the fast tier runs (pytest -m unit), each mutant against the tests that called its function; the
# whole scope takes about an hour on 2 cores (docs/mutation.md).
#
# Environment:
#   MUTATION_JOBS     parallel mutant workers (default 2)
#   MUTATION_TIMEOUT  wall-clock limit of the mutmut run in seconds (default 3600); an interrupted run
#                     still reports, its unchecked mutants listed as "not checked"
#   MUTATION_DIFFS    print the diff of each survivor (default 1; 0: names only)
#
# Exit status: 0 when the run finished, 1 when mutmut failed (clean tests failing, say), 124 when it
# ran past MUTATION_TIMEOUT. The score itself never fails the script: read it.
set -uo pipefail

cd "$(dirname "$0")/.."
PY=.venv/bin/python
MUTMUT=.venv/bin/mutmut
JOBS=${MUTATION_JOBS:-2}
LIMIT=${MUTATION_TIMEOUT:-3600}

bash scripts/setup.sh  # mutmut is a locked package of requirements.lock, like the test tools

# One thread per BLAS/OpenMP pool: mutmut forks a worker per mutant from a process that has imported
# torch, and a forked OpenMP pool can hang; it is also kinder to a shared machine.
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 NUMEXPR_NUM_THREADS=1
export PYTHONHASHSEED=0

status=0
if [ "${1:-}" != "--report" ]; then
    # Every path of the test selection must exist (a moved test directory would make pytest exit 4).
    missing=$("$PY" - <<'EOF'
import tomllib
from pathlib import Path
cfg = tomllib.loads(Path("pyproject.toml").read_text())["tool"]["mutmut"]
print(" ".join(p for p in cfg["pytest_add_cli_args_test_selection"] if not p.startswith("-") and not Path(p).exists()))
EOF
)
    if [ -n "$missing" ]; then
        echo "scripts/mutation.sh: test paths of [tool.mutmut] not found: $missing" >&2
        exit 1
    fi
    if [ -z "${MUTATION_KEEP:-}" ]; then
        rm -rf mutants  # a fresh copy: mutmut never deletes files that were removed from the tree
    fi
    start=$(date +%s)
    # mutmut redraws its progress line with carriage returns: keep the last state of each run of them.
    timeout --signal=INT --kill-after=60 "$LIMIT" "$MUTMUT" run --max-children "$JOBS" 2>&1 | "$PY" -u -c '
import sys
spinner, last = "\u280b\u2819\u2839\u2838\u283c\u2834\u2826\u2827\u2807\u280f", None
for raw in sys.stdin.buffer:
    for part in raw.decode(errors="replace").rstrip("\n").split("\r"):
        if not part.strip():
            continue
        if part[0] in spinner:
            last = part.rstrip()
            continue
        if last:
            print(last)
            last = None
        print(part.rstrip())
if last:
    print(last)
'
    status=${PIPESTATUS[0]}
    echo "mutmut run: exit status $status after $(( $(date +%s) - start )) s"
fi

if [ ! -d mutants ]; then
    echo "no mutants/ directory: run without --report first" >&2
    exit 1
fi

# The score and the survivors, read from mutmut's own result files (what `mutmut results` lists).
"$PY" - "${MUTATION_DIFFS:-1}" <<'EOF'
import sys
from collections import Counter

from mutmut.mutation.data import SourceFileMutationData
from mutmut.mutation.diff_apply import get_diff_for_mutant
from mutmut.stats import status_by_exit_code
from mutmut.utils.file_utils import walk_mutatable_files

show_diffs = sys.argv[1] != "0"
by_status: dict[str, list[str]] = {}
per_file: dict[str, Counter] = {}
for path in walk_mutatable_files():
    m = SourceFileMutationData(path=path)
    m.load()
    for key, code in m.exit_code_by_key.items():
        status = status_by_exit_code[code]
        by_status.setdefault(status, []).append(key)
        per_file.setdefault(str(path), Counter())[status] += 1

caught = ("killed", "timeout", "caught by type check", "segfault")
killed = sum(len(by_status.get(s, [])) for s in caught)
total = sum(len(v) for s, v in by_status.items() if s != "skipped")
print()
print("per file (killed / mutants):")
for path, c in sorted(per_file.items()):
    n = sum(v for s, v in c.items() if s != "skipped")
    if n:
        k = sum(c[s] for s in caught)
        print(f"  {path}: {k}/{n}" + "".join(f", {c[s]} {s}" for s in sorted(c) if s not in caught and c[s]))
print()
print("status counts: " + ", ".join(f"{s} {len(v)}" for s, v in sorted(by_status.items())))
pct = 100.0 * killed / total if total else 0.0
print(f"mutation score: {killed}/{total} killed ({pct:.1f} %)")
for status in ("survived", "no tests", "suspicious", "not checked", "check was interrupted by user"):
    names = sorted(by_status.get(status, []))
    if not names:
        continue
    print()
    print(f"{status} ({len(names)}):")
    for name in names:
        print(f"  {name}")
        if show_diffs and status in ("survived", "no tests", "suspicious"):
            try:
                diff = get_diff_for_mutant(name)
            except Exception as exc:  # a stale mutant of a file that changed since
                diff = f"(no diff: {exc})"
            print("\n".join("      " + line for line in diff.splitlines()[2:]))
EOF
exit "$status"
