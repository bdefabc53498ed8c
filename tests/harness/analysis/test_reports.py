"""report, compare and sweep on small runs made here; rerun recordings."""

import json
from pathlib import Path

import pytest

from harness.analysis.compare import compare_runs
from harness.cli import main
from harness.eval.config import EvalConfig
from harness.eval.rundir import load_run
from harness.eval.runner import run_eval
from harness.eval.sweep import run_sweep
from harness.metrics.stats import mcnemar_exact

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for spec in ("oracle", "noisy-oracle:trans_m=0.05", "dummy"):
        d = root / spec.replace(":", "_").replace("=", "_")
        run_eval(EvalConfig("OpenDrawer-v2", spec, episodes=4, seed=2), d, rerun=spec == "oracle")
        out[spec] = d
    return out


def test_mcnemar_exact_known_values() -> None:
    # 1 vs 9 discordant pairs: two-sided binomial p = 2 * P(X <= 1 | n=10, 0.5) = 22/1024
    a = [True] * 9 + [False] + [True] * 5
    b = [False] * 9 + [True] + [True] * 5
    res = mcnemar_exact(a, b)
    assert res["a_only"] == 9 and res["b_only"] == 1 and res["p_value"] == pytest.approx(22 / 1024)
    assert mcnemar_exact([True, False], [True, False])["p_value"] == 1.0


def test_compare_pairs_by_seed(runs: dict[str, Path], tmp_path: Path) -> None:
    result = compare_runs(
        [load_run(runs["oracle"]), load_run(runs["dummy"]), load_run(runs["noisy-oracle:trans_m=0.05"])]
    )
    pair = result["pairs"][0]
    assert pair["paired_episodes"] == 4 and pair["mcnemar"]["a_only"] == 4 and pair["success_difference"] == -1.0
    assert pair["error_differences"]["translation_error_m"]["median_difference"] > 0.05
    assert set(result["rank_correlation_error_vs_success"]) == {
        "rotation_error_deg",
        "translation_error_m",
        "axis_angle_error_deg",
    }
    js = tmp_path / "cmp.json"
    assert main(["compare", str(runs["oracle"]), str(runs["dummy"]), "--json", str(js)]) == 0
    assert json.loads(js.read_text())["pairs"][0]["b"]["estimator"] == "dummy"


def test_report_and_tolerance_curves(runs: dict[str, Path], tmp_path: Path) -> None:
    sweep = run_sweep(
        "OpenDrawer-v2",
        tmp_path / "sweep",
        episodes=2,
        seed=2,
        levels={"rot_deg": [0.0, 30.0], "trans_m": [0.0, 0.08], "axis_deg": [0.0, 30.0]},
    )
    curve = sweep["curves"]["trans_m"]
    assert curve[0]["success_rate"] >= curve[-1]["success_rate"]
    out = tmp_path / "report"
    assert main(["report", *map(str, runs.values()), str(tmp_path / "sweep"), "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    for heading in (
        "## Success",
        "## Errors per part",
        "## Success against error",
        "## Failure classes",
        "## Success by visible ratio",
        "## Timing",
        "## Tolerance curves",
        "predicted",
    ):
        assert heading in text
    for png in ("success.png", "failures.png", "errors_OpenDrawer-v2.png", "tolerance_OpenDrawer-v2.png"):
        assert (out / png).stat().st_size > 1000


def test_rerun_recordings_hold_the_scene(runs: dict[str, Path]) -> None:
    files = sorted((runs["oracle"] / "rerun").glob("*.rrd"))
    assert len(files) == 4
    blob = files[0].read_bytes()
    assert blob[:4] == b"RRF2"
    for entity in (
        b"world/points",
        b"world/gt/drawer_0",
        b"world/est/drawer_0",
        b"world/plan/waypoints",
        b"world/robot/tcp",
        b"plots/progress",
    ):
        assert entity in blob


def test_a_sweep_on_user_objects_records_them(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tests.tasks.user_asset import write_asset

    asset = write_asset(tmp_path / "notebook")
    levels = {"rot_deg": [0.0], "trans_m": [0.0], "axis_deg": [0.0]}
    data = run_sweep("OpenLaptop-v2", tmp_path / "sweep", episodes=1, levels=levels, asset=str(asset))
    assert data["asset"] == str(asset)
    run = load_run(tmp_path / "sweep" / "OpenLaptop-v2" / "rot_deg_0")
    assert run.records[0].instance == "urdf/notebook"
    assert main(["sweep", "--asset", str(asset), "--out", str(tmp_path / "x")]) == 2  # two tasks, one category
    assert "give the one --task that opens them" in capsys.readouterr().err
