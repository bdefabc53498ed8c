"""A real third-party package, installed into a temporary directory, evaluated by name."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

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


def test_plugin_estimators_work_by_name_and_faults_are_recorded(plugin_path: Path, tmp_path: Path) -> None:
    runs = {
        "test-centroid:scale=2": "OpenLaptop-v1",
        "test-sneaky": "OpenLaptop-v1",
        "test-crash": "OpenLaptop-v1",
        "test-hang": "OpenLaptop-v1",
    }
    for spec, task in runs.items():
        out = tmp_path / spec.replace(":", "_").replace("=", "_")
        proc = _apeloop(
            plugin_path,
            "eval",
            "--task",
            task,
            "--estimator",
            spec,
            "--episodes",
            "2",
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "1",
            "--episode-timeout",
            "20",
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
        assert len(records) == 2 and len({r["seed"] for r in records}) == 2
        failures = {r["failure"] for r in records}
        if spec.startswith("test-crash"):
            assert failures == {"worker_crashed"} and "exited with code 3" in records[0]["error"]
        elif spec.startswith("test-hang"):
            assert failures == {"worker_timeout"} and "watchdog" in records[0]["error"]
        else:  # valid but uninformed estimates: evaluated, never handed ground truth
            assert failures <= {"no_ik_solution", "missed_grasp", "collision", "timeout"}, failures
        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes"] == 2 and summary["success_rate"] == 0.0
