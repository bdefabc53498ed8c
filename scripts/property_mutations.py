"""Realistic one-line bugs in what decides success, one at a time: apply it, run the tests that state the
property it breaks, print whether they caught it (and how), put the file back.

    .venv/bin/python scripts/property_mutations.py            # every change
    ONLY=progress TESTS=tests/tasks/test_success_sim.py .venv/bin/python scripts/property_mutations.py
"""

import os
import subprocess
from pathlib import Path

os.chdir(Path(__file__).resolve().parent.parent)
CASES = [
    (
        "laptop counted 10 % short",
        "tasks/success.py",
        "return bool(angle >= amount and not unstable)",
        "return bool(angle >= 0.9 * amount and not unstable)",
        "tests/tasks/test_success.py tests/tasks/test_success_sim.py",
    ),
    (
        "blow-up as success (drawer info)",
        "tasks/success.py",
        "other_motion <= other_tolerance and not unstable)",
        "other_motion <= other_tolerance)",
        "tests/tasks/test_success.py tests/tasks/test_success_sim.py",
    ),
    (
        "blow-up as success (laptop info)",
        "tasks/success.py",
        "return bool(angle >= amount and not unstable)",
        "return bool(angle >= amount)",
        "tests/tasks/test_success.py tests/tasks/test_success_sim.py",
    ),
    (
        "progress from zero",
        "tasks/success.py",
        "np.subtract(states, initial, dtype=np.float64)[index]",
        "np.asarray(states, dtype=np.float64)[index]",
        "tests/tasks/test_success.py tests/tasks/test_success_sim.py",
    ),
    (
        "drawer success from zero",
        "tasks/success.py",
        "delta = np.subtract(states, initial, dtype=np.float64)",
        "delta = np.asarray(states, dtype=np.float64)",
        "tests/tasks/test_success.py tests/tasks/test_success_sim.py",
    ),
    (
        "neighbour's handle taken",
        "policies/handles.py",
        "    groups = [g for g in groups if np.all(np.abs(np.median(proud[g, 1:], axis=0)) <= e[1:])]\n",
        "",
        "tests/policies/test_handles.py",
    ),
    (
        "depth noise grows with z",
        "tasks/noise.py",
        "* self.sigma_at_1m * d**2",
        "* self.sigma_at_1m * d",
        "tests/tasks/test_noise.py",
    ),
    (
        "reach limit raised",
        "tasks/assets/import_rules.py",
        "DRAWER_REACH = 0.60",
        "DRAWER_REACH = 0.70",
        "tests/tasks/assets/test_partnet.py",
    ),
    (
        "privilege by isinstance (is_privileged)",
        "harness/eval/factory.py",
        "return type(estimator) in PRIVILEGED",
        "return isinstance(estimator, PRIVILEGED)",
        "tests/harness/eval/test_episode_outcome.py",
    ),
    (
        "privilege by subclass (open_estimator)",
        "harness/eval/factory.py",
        "if any(target is p for p in PRIVILEGED):",
        "if any(issubclass(target, p) for p in PRIVILEGED):",
        "tests/harness/eval/test_episode_outcome.py",
    ),
    (
        "failure class recorded as success",
        "harness/eval/episode.py",
        'fields["success"] = state.success and fields["failure"] is None',
        'fields["success"] = state.success',
        "tests/harness/eval/test_episode_outcome.py",
    ),
]
ONLY = os.environ.get("ONLY")
for name, path, old, new, tests in CASES:
    if ONLY and not name.startswith(ONLY):
        continue
    tests = os.environ.get("TESTS", tests)
    p = Path(path)
    src = p.read_text()
    assert src.count(old) == 1, (name, src.count(old))
    p.write_text(src.replace(old, new))
    try:
        r = subprocess.run(
            [".venv/bin/python", "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *tests.split()],
            capture_output=True,
            text=True,
        )
    finally:
        p.write_text(src)
    lines = r.stdout.splitlines()
    failed = [ln for ln in lines if ln.startswith("FAILED")]
    err = [ln for ln in lines if ln.startswith("E   ")][:1]
    print(
        f"## {name}\n  {path}: {old.strip()!r} -> {new.strip()!r}\n  "
        + (
            "CAUGHT: " + (failed[0] if failed else "?") + "\n  " + (err[0].strip() if err else "")
            if r.returncode
            else "NOT CAUGHT"
        ),
        flush=True,
    )
