import json
from pathlib import Path

import pytest

from dicart import bench
from dicart.paper import PAPER_ARTIMAGE, compare_to_paper
from harness.cli import main


def test_bench_measures_latency_and_share_of_closed_loop_episodes(tiny_laptop_model: Path) -> None:
    r = bench.run("laptop", steps=3, repeats=2, checkpoint=str(tiny_laptop_model), episodes=1)
    assert r["repeats"] == 2 and r["episodes"] == 1
    assert 0 < r["min_s"] <= r["median_s"] <= r["max_s"]
    assert 0 < r["median_share"] < 1 and r["median_episode_s"] > r["min_s"]


def _summary(rot_mean: float, failed: int) -> dict:
    stats = {"mean": rot_mean, "median": rot_mean / 2, "n": 10, "failed": failed}
    small = {"mean": 0.01, "median": 0.01, "n": 10, "failed": 0}
    return {
        "task": "OpenLaptop-v1",
        "estimator": "dicart",
        "episodes": 10,
        "per_part": {
            "base": {"rotation_error_deg": stats, "translation_error_m": small},
            "lid": {"rotation_error_deg": small, "translation_error_m": small},
        },
        "per_joint": {
            "lid": {"axis_angle_error_deg": {**small, "mean": 0.9}, "axis_distance_error_m": small},
        },
    }


def test_paper_rows_compare_means_and_count_failures_against_the_estimator() -> None:
    rows = {(r["item"], r["error"]): r for r in compare_to_paper(_summary(3.0, 0))}
    assert rows["base", "rotation (deg)"]["meets"] and rows["base", "rotation (deg)"]["paper_mean"] == 3.2
    assert not rows["lid", "axis angle (deg)"]["meets"]  # 0.9 > the paper's 0.8
    assert rows["lid", "axis distance (m)"]["paper_mean"] == PAPER_ARTIMAGE["laptop"]["axis_distance_m"][0]
    failed = {(r["item"], r["error"]): r for r in compare_to_paper(_summary(1.0, 2))}
    assert not failed["base", "rotation (deg)"]["meets"]  # a failed estimate is never better than the paper
    assert compare_to_paper({**_summary(1.0, 0), "task": "PushCube-v1"}) == []


def test_accuracy_command_prints_the_table_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps(_summary(3.0, 0)))
    (run / "episodes.jsonl").write_text("")
    assert main(["accuracy", str(run), "--json", str(tmp_path / "acc.json")]) == 0
    assert "| base | rotation (deg) | 3 | 1.5 | 0 | 3.2 | yes |" in capsys.readouterr().out
    assert json.loads((tmp_path / "acc.json").read_text())[0]["task"] == "OpenLaptop-v1"
