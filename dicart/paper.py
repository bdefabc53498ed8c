"""The DICArt paper's ArtImage results (mean per part) and a run's errors set beside them.

``apeloop accuracy RUN_DIR...`` prints, for every run of a category the paper covers, the mean
and median errors per part and joint next to the paper's means, and whether each one is at least
as good. The numbers below are the paper's (ArtImage, mean over the test set); parts and joints
are matched by name in the category's order (drawer: body, then drawers 0-2; laptop: base, lid);
a part or joint the paper has no number for (a fourth drawer) is listed with ``-``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harness.contract import CATEGORIES
from harness.eval.records import MetricSummary, Run, RunSummary

PAPER_ARTIMAGE: dict[str, dict[str, list[float]]] = {
    "drawer": {
        "rotation_deg": [1.7, 1.7, 1.7, 1.7],
        "translation_m": [0.041, 0.085, 0.091, 0.071],
        "axis_deg": [1.4, 1.8, 1.9],
    },
    "laptop": {
        "rotation_deg": [3.2, 3.9],
        "translation_m": [0.045, 0.040],
        "axis_deg": [0.8],
        "axis_distance_m": [0.04],
    },
}


POSE_DISTRIBUTION_NOTE = (
    "Not a like-for-like comparison: ArtImage renders each object from viewpoints spread around it, "
    "with its own instances, and reports means over its test set. apeloop's closed-loop tasks view "
    "the object from one camera fixed to the robot's table (3 cm jitter), the object turned by up to "
    "35 degrees on the table (a constant guess is about 17 degrees off in the camera frame: see "
    "mean-pose); `--viewpoint wide` draws viewpoints around the object instead (azimuth +-75, "
    "elevation 15-65 degrees, 0.7-1.3 m)."
)
"""How the tasks' pose distribution differs from ArtImage's: printed under every comparison."""


def _category_of_task(task: str) -> str | None:
    return next((n for n in CATEGORIES.names() if CATEGORIES.get(n).task_id == task), None)


def _row(name: str, kind: str, stats: MetricSummary, paper: list[float], index: int) -> dict[str, Any]:
    """One row; ``paper[index]`` is the paper's mean (``-`` past the end of the paper's list)."""
    value = paper[index] if 0 <= index < len(paper) else None
    return {
        "item": name,
        "error": kind,
        "mean": stats.mean,
        "median": stats.median,
        "failed": stats.failed,
        "paper_mean": "-" if value is None else value,
        "meets": value is not None and stats.mean is not None and stats.failed == 0 and stats.mean <= value,
    }


def compare_to_paper(summary: RunSummary) -> list[dict[str, Any]]:
    """Rows (part or joint, error kind, mean, median, paper mean, meets) for one run's summary;
    empty when the paper has no numbers for the run's category."""
    category = _category_of_task(summary.task)
    if category not in PAPER_ARTIMAGE:
        return []
    paper, names = PAPER_ARTIMAGE[category], list(CATEGORIES.get(category).parts)
    order = {name: i for i, name in enumerate(names)}
    rows = []
    for part, v in sorted(summary.per_part.items(), key=lambda kv: order.get(kv[0], len(names))):
        i = order.get(part, -1)
        rows.append(_row(part, "rotation (deg)", v["rotation_error_deg"], paper["rotation_deg"], i))
        rows.append(_row(part, "translation (m)", v["translation_error_m"], paper["translation_m"], i))
    for joint, v in sorted(summary.per_joint.items(), key=lambda kv: _joint_index(kv[0], order)):
        j = _joint_index(joint, order)
        rows.append(_row(joint, "axis angle (deg)", v["axis_angle_error_deg"], paper["axis_deg"], j))
        if "axis_distance_m" in paper:
            rows.append(_row(joint, "axis distance (m)", v["axis_distance_error_m"], paper["axis_distance_m"], j))
    return rows


def _joint_index(joint: str, order: dict[str, int]) -> int:
    """A joint's index among the category's joints: its child's part index less one (joints are
    keyed by their child part's name or ``parent->child``); -1 when unknown."""
    child = joint.split("->")[-1]
    return order[child] - 1 if child in order else -1


def target_rows(run: Run) -> list[dict[str, Any]]:
    """Rows for the episode's target part (the drawer or lid to open), whichever part it was:
    mean and median rotation and translation error over the episodes (a failed estimate is
    +inf: it makes the mean infinite and counts in ``failed``). No paper number: the paper
    reports per part."""
    rows = []
    for key, kind in (("rotation_error_deg", "rotation (deg)"), ("translation_error_m", "translation (m)")):
        errors = np.array(run.target_errors(key), dtype=np.float64)
        finite = np.isfinite(errors)
        rows.append(
            {
                "item": "target part",
                "error": kind,
                "mean": float(errors.mean()) if finite.all() and len(errors) else None,
                "median": float(np.median(errors)) if len(errors) else None,
                "failed": int((~finite).sum()),
                "paper_mean": "-",
                "meets": False,
            }
        )
    return rows


def to_markdown(summary: RunSummary, rows: list[dict[str, Any]]) -> str:
    """One run's rows as a markdown table (rows without a paper number say ``-`` there)."""

    def f(x: float | None) -> str:
        return "inf" if x is None else f"{x:.4g}"

    lines = [
        f"### {summary.task} · {summary.estimator} ({summary.episodes} episodes)",
        "",
        "| part / joint | error | mean | median | failed | paper (ArtImage mean) | at least as good |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['item']} | {r['error']} | {f(r['mean'])} | {f(r['median'])} | {r['failed']} | {r['paper_mean']} | {('yes' if r['meets'] else 'no') if r['paper_mean'] != '-' else '-'} |"
        for r in rows
    ]
    return "\n".join([*lines, "", POSE_DISTRIBUTION_NOTE])
