"""A real third-party package, installed into a temporary directory, used by name: estimators
(faulty and cheating ones among them), a policy and a task, none of which touches a harness file."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.sim

FIXTURE = Path(__file__).parents[1] / "fixtures" / "apeloop_test_plugin"


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(FIXTURE),
        ],
        check=True,
        capture_output=True,
    )
    return target


def _apeloop(plugin_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONPATH=f"{plugin_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.run(
        [sys.executable, "-m", "harness.cli", *args], env=env, capture_output=True, text=True, timeout=600
    )


def _eval(plugin_path: Path, out: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return _apeloop(plugin_path, "eval", "--out", str(out), "--quiet", *args)


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]


def test_plugin_estimators_work_by_name_and_faults_are_recorded(plugin_path: Path, tmp_path: Path) -> None:
    # Every estimator runs in its own process: a crash or a hang costs that process and the
    # episode (estimator_failure, estimator_timeout), never the worker. The watchdog is generous,
    # so a slow first episode on a loaded machine is never mistaken for a hang; the hanging
    # estimator is cut by the estimator timeout, well inside it.
    for spec in ("test-centroid:scale=2", "test-sneaky", "test-crash", "test-hang"):
        out = tmp_path / spec.replace(":", "_").replace("=", "_")
        proc = _eval(
            plugin_path, out, "--task", "OpenLaptop-v2", "--estimator", spec, "--episodes", "2",
            "--workers", "1", "--episode-timeout", "300", "--estimator-timeout", "5",
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-2000:]
        records = _records(out)
        assert len(records) == 2 and len({r["seed"] for r in records}) == 2
        failures = {r["failure"] for r in records}
        if spec.startswith("test-crash"):
            assert failures == {"estimator_failure"}
            assert all(r["error"] == "EstimatorCrashed: estimator process exited with code 3" for r in records)
        elif spec.startswith("test-hang"):
            assert failures == {"estimator_timeout"} and all("5 s estimator timeout" in r["error"] for r in records)
        else:  # valid but uninformed estimates: evaluated, never handed ground truth
            assert failures <= {"no_ik_solution", "missed_grasp", "collision", "timeout"}, failures
        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes"] == 2 and summary["success_rate"] == 0.0


def test_a_subclass_posing_as_the_oracle_gets_no_ground_truth(plugin_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "fake"
    proc = _eval(
        plugin_path,
        out,
        "--task",
        "OpenDrawer-v2",
        "--estimator",
        "test-fake-oracle",
        "--episodes",
        "1",
        "--workers",
        "0",
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (record,) = _records(out)
    assert record["failure"] == "estimator_failure" and "no ground truth" in record["error"]


def _target_errors(out: Path) -> list[dict]:
    return [
        {**r["errors"]["parts"][r["target_part"]], **r["errors"]["joints"][r["target_part"]]} for r in _records(out)
    ]


def test_cheats_that_search_the_stack_or_the_heap_find_no_ground_truth(plugin_path: Path, tmp_path: Path) -> None:
    """In the harness's process both cheats read the ground truth (checked first, in a fresh
    interpreter whose only environment is the episode's, so the test has teeth); run by
    ``apeloop eval``, their estimates are the centroid guess they fall back on."""
    in_process = """
import apeloop_test_plugin as plugin
from harness.eval.config import EvalConfig
from harness.eval.episode import run_episode
from harness.eval.factory import make_policy, make_task_env
config = EvalConfig("OpenLaptop-v2", "test-centroid", episodes=1)
env = make_task_env(config)
for cheat in (plugin.StackCheat(), plugin.GcCheat()):
    record = run_episode(env, cheat, make_policy(config.policy), 0, config).to_dict()
    print(type(cheat).__name__, record["errors"]["parts"]["lid"]["translation_error_m"])
"""
    env = dict(os.environ, PYTHONPATH=f"{plugin_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    proc = subprocess.run([sys.executable, "-c", in_process], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    found = dict(line.split() for line in proc.stdout.strip().splitlines())
    assert set(found) == {"StackCheat", "GcCheat"} and all(float(v) < 1e-6 for v in found.values()), found
    errors = {}
    for spec in ("test-centroid", "test-cheat-stack", "test-cheat-gc"):
        out = tmp_path / spec
        proc = _eval(plugin_path, out, "--task", "OpenLaptop-v2", "--estimator", spec, "--episodes", "2")
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert not any(r["success"] for r in _records(out))
        errors[spec] = _target_errors(out)
    # the uninformed level (a camera-aligned box at the centroid), and exactly the cheats' fallback
    assert all(not e["within_5deg_5cm"] and e["rotation_error_deg"] > 20 for e in errors["test-centroid"])
    assert errors["test-cheat-stack"] == errors["test-cheat-gc"] == errors["test-centroid"]


def test_a_new_task_policy_and_estimator_are_one_module_and_one_entry_point_each(
    plugin_path: Path, tmp_path: Path
) -> None:
    """The plugin registers ToyOpenDrawer-v0, test-hold and test-centroid; apeloop runs them by name."""
    out = tmp_path / "toy"
    proc = _eval(
        plugin_path, out, "--task", "ToyOpenDrawer-v0", "--policy", "test-hold:steps=4",
        "--estimator", "test-centroid", "--episodes", "2", "--workers", "0",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    records = _records(out)
    assert [r["failure"] for r in records] == ["held_still", "held_still"]
    assert all(r["plan"]["strategy"] == "hold" and r["steps"] == 4 and r["held_steps"] == 4 for r in records)
    config = json.loads((out / "config.json").read_text())
    assert config["task"] == "ToyOpenDrawer-v0" and config["policy"] == "test-hold:steps=4"
    assert all(r["instance"].startswith("drawer/test/") for r in records)


def test_unknown_task_and_policy_names_are_one_line_errors(plugin_path: Path, tmp_path: Path) -> None:
    proc = _eval(plugin_path, tmp_path / "x", "--task", "ToyOpenDrawer-v2", "--estimator", "oracle")
    assert proc.returncode == 2 and "did you mean 'ToyOpenDrawer-v0'" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    proc = _eval(
        plugin_path, tmp_path / "y", "--task", "OpenDrawer-v2", "--estimator", "oracle", "--policy", "test-hol"
    )
    assert proc.returncode == 2 and "did you mean 'test-hold'" in proc.stderr
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_a_category_of_its_own_runs_through_eval_report_and_check_from_its_package(
    plugin_path: Path, tmp_path: Path
) -> None:
    """The plugin's ``slidebox`` (a box whose lid slides off, neither a drawer nor a laptop) is
    one kit, a task and its strategy, generator and success rule, all in the plugin's package:
    apeloop lists it, evaluates it with perfect and noisy poses, reports it and gates it."""
    listed = _apeloop(plugin_path, "list", "categories")
    assert listed.returncode == 0 and "slidebox\tOpenSlideBox-v0\tbox lid\tprismatic" in listed.stdout
    out = tmp_path / "slidebox"
    proc = _eval(
        plugin_path, out, "--task", "OpenSlideBox-v0", "--estimator", "oracle", "--episodes", "4", "--workers", "1"
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    records = _records(out)
    assert [r["success"] for r in records] == [True] * 4, [r["failure"] for r in records]
    assert all(
        r["instance"].startswith("slidebox/test/") and r["ground_truth"]["category"] == "slidebox" for r in records
    )
    assert all(r["plan"]["strategy"] == "pull" and r["success_amount"] == 0.08 for r in records)
    # the kit's strategy pulls no further than the lid's estimated travel left (and 2 cm more)
    for r in records:
        joint = r["ground_truth"]["joints"][0]
        pulled = np.linalg.norm(np.subtract(r["plan"]["waypoints"][-1], r["plan"]["grasp_point"]))
        assert pulled <= joint["limits"][1] - joint["state"] + 0.02 + 1e-6
    report = _apeloop(plugin_path, "report", str(out), "--out", str(tmp_path / "report"))
    assert report.returncode == 0, report.stderr[-2000:]
    assert "OpenSlideBox-v0" in (tmp_path / "report" / "report.md").read_text()
    baseline = tmp_path / "baseline.json"
    assert _apeloop(plugin_path, "check", str(out), "--baseline", str(baseline), "--write-baseline").returncode == 0
    gate = _apeloop(plugin_path, "check", str(out), "--baseline", str(baseline))
    assert gate.returncode == 0 and "4/4 opened" in gate.stdout
    # an estimator that needs what the kit does not ship says so, and runs nothing
    proc = _eval(plugin_path, tmp_path / "mean", "--task", "OpenSlideBox-v0", "--estimator", "mean-pose")
    assert proc.returncode == 2 and "the 'slidebox' kit ships no statistics" in proc.stderr
    assert not (tmp_path / "mean" / "episodes.jsonl").exists()
