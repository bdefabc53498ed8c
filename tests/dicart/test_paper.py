"""A run's errors beside the DICArt paper's ArtImage means (``dicart/paper.py``)."""

from __future__ import annotations

import pytest

from dicart.paper import PAPER_ARTIMAGE, compare_to_paper
from harness.eval.records import RunSummary
from tests.dicart.test_cli import _summary

pytestmark = pytest.mark.unit


def _run(rot_mean: float, failed: int, task: str = "OpenLaptop-v2") -> RunSummary:
    d = _summary(task)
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
