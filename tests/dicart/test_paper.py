"""A run's errors beside the DICArt paper's ArtImage means (``dicart/paper.py``)."""

from __future__ import annotations

import pytest

from dicart.paper import PAPER_ARTIMAGE, PAPER_BASELINES, compare_to_paper, target_rows, to_markdown
from harness.eval.records import RunSummary
from tests.dicart.test_cli import _summary

pytestmark = pytest.mark.unit


def _run(rot_mean: float, failed: int, task: str = "OpenLaptop-v2", estimator: str = "") -> RunSummary:
    d = _summary(task)
    d["estimator"] = estimator or d["estimator"]
    d["per_part"]["base"]["rotation_error_deg"] = {"mean": rot_mean, "median": rot_mean / 2, "n": 10, "failed": failed}
    return RunSummary.from_dict(d)


def test_paper_rows_compare_means_and_count_failures_against_the_estimator() -> None:
    rows = {(r["item"], r["error"]): r for r in compare_to_paper(_run(3.0, 0))}
    assert rows["base", "rotation (deg)"]["meets"] and rows["base", "rotation (deg)"]["paper_mean"] == 3.2
    assert not rows["lid", "axis angle (deg)"]["meets"]  # 0.9 > the paper's 0.8
    assert rows["lid", "axis distance (m)"]["paper_mean"] == PAPER_ARTIMAGE["laptop"]["axis_distance_m"][0]
    failed = {(r["item"], r["error"]): r for r in compare_to_paper(_run(1.0, 2))}
    assert not failed["base", "rotation (deg)"]["meets"]  # a failed estimate is never better than the paper
    assert compare_to_paper(_run(1.0, 0, "PushCube-v1")) == []


class _FakeRun:
    """What target_rows reads of a Run: the target errors of its episodes."""

    def __init__(self, errors: dict[str, list[float]]) -> None:
        self.errors = errors

    def target_errors(self, key: str) -> list[float]:
        return self.errors[key]


def test_target_rows_are_the_means_and_medians_of_the_target_errors() -> None:
    run = _FakeRun({"rotation_error_deg": [1.0, 2.0, 6.0], "translation_error_m": [0.01, 0.03, 0.02]})
    rows = {r["error"]: r for r in target_rows(run)}  # type: ignore[arg-type]
    assert rows["rotation (deg)"]["mean"] == pytest.approx(3.0) and rows["rotation (deg)"]["median"] == 2.0
    assert rows["translation (m)"]["mean"] == pytest.approx(0.02) and rows["translation (m)"]["failed"] == 0
    failed = {r["error"]: r for r in target_rows(_FakeRun({k: [1.0, float("inf")] for k in run.errors}))}  # type: ignore[arg-type]
    assert failed["rotation (deg)"]["mean"] is None and failed["rotation (deg)"]["failed"] == 1
    assert all(r["item"] == "target part" and r["paper_mean"] == "-" for r in failed.values())


def test_parts_are_matched_by_name_and_a_fourth_drawer_has_no_paper_number() -> None:
    """A run over cabinets of varied layout: its parts arrive in any order, and the paper reports
    a body and three drawers only."""
    d = _summary("OpenDrawer-v2")
    parts = ("drawer_3", "drawer_1", "body", "drawer_0", "drawer_2")
    d["per_part"] = {
        p: {"rotation_error_deg": {"mean": 1.0, "median": 1.0, "n": 4, "failed": 0}}
        | {"translation_error_m": {"mean": 0.08, "median": 0.08, "n": 4, "failed": 0}}
        for p in parts
    }
    d["per_joint"] = {
        p: {"axis_angle_error_deg": {"mean": 1.6, "median": 1.6, "n": 4, "failed": 0}} for p in parts if p != "body"
    }
    rows = compare_to_paper(RunSummary.from_dict(d))
    trans = {r["item"]: r for r in rows if r["error"] == "translation (m)"}
    assert list(trans) == ["body", "drawer_0", "drawer_1", "drawer_2", "drawer_3"]
    paper = PAPER_ARTIMAGE["drawer"]
    assert [trans[p]["paper_mean"] for p in trans] == [*paper["translation_m"], "-"]
    meets = [trans[p]["meets"] for p in trans]
    assert meets == [False, True, True, False, None]  # 0.08 m against 0.041, 0.085, 0.091, 0.071 and none
    axis = {r["item"]: r for r in rows if r["error"] == "axis angle (deg)"}
    assert [axis[j]["paper_mean"] for j in ("drawer_0", "drawer_1", "drawer_2", "drawer_3")] == [
        *paper["axis_deg"],
        "-",
    ]


def test_a_baseline_is_set_against_its_own_row_of_the_paper() -> None:
    """ancsh runs against A-NCSH's row, genpose against GenPose's; a range gives no verdict."""
    rows = {(r["item"], r["error"]): r for r in compare_to_paper(_run(5.35, 0, estimator="ancsh:variant=npcs"))}
    assert rows["base", "rotation (deg)"]["paper_mean"] == PAPER_BASELINES["ancsh"][1]["laptop"]["rotation_deg"][0]
    assert not rows["base", "rotation (deg)"]["meets"]  # 5.35 > A-NCSH's 5.3
    assert rows["base", "translation (m)"]["paper_mean"] == "-" and rows["base", "translation (m)"]["meets"] is None
    genpose = {(r["item"], r["error"]): r for r in compare_to_paper(_run(5.35, 0, estimator="genpose:samples=8"))}
    assert (
        genpose["base", "rotation (deg)"]["paper_mean"] == 5.3 and genpose["lid", "rotation (deg)"]["paper_mean"] == 6.1
    )
    drawer = _summary("OpenDrawer-v2")
    drawer["estimator"] = "genpose"
    drawer["per_part"] = {
        "body": {
            "rotation_error_deg": {"mean": 1.0, "median": 1.0, "n": 4, "failed": 0},
            "translation_error_m": {"mean": 0.01, "median": 0.01, "n": 4, "failed": 0},
        }
    }
    drawer["per_joint"] = {}
    summary = RunSummary.from_dict(drawer)
    body = {r["error"]: r for r in compare_to_paper(summary)}
    assert body["rotation (deg)"]["meets"] and body["translation (m)"]["paper_mean"] == "0.125-0.166"
    assert body["translation (m)"]["meets"] is None
    text = to_markdown(summary, compare_to_paper(summary))
    assert "paper: GenPose" in text and "Table 2, I-II" in text and "| 0.125-0.166 | - |" in text
    assert "paper: DICArt" in to_markdown(_run(3.0, 0), compare_to_paper(_run(3.0, 0)))
