"""The DICArt paper's ArtImage results (mean per part) and a run's errors set beside them.

``apeloop accuracy RUN_DIR...`` prints, for every run of a category the paper covers, the mean
and median errors per part and joint next to the paper's means for the same method, and whether
each one is at least as good: a run of ``ancsh`` against the paper's A-NCSH row, one of
``genpose`` (the continuous twin, ``baselines/genpose``) against its GenPose row, any other
estimator against DICArt's. The numbers below are the paper's (ArtImage, mean over the test set);
parts and joints are matched by name in the category's order (drawer: body, then drawers 0-2;
laptop: base, lid); a part or joint the paper has no number for (a fourth drawer, a baseline's
translation on the laptop) is listed with ``-``, and where we read only the range of a
baseline's per-part means (its drawers) the row gives that range and no verdict.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from harness.contract import CATEGORIES
from harness.eval import MetricSummary, Run, RunSummary

Paper = dict[str, list[float] | tuple[float, float]]
"""Per error kind, the means per part or joint in the category's order, or (lo, hi): the range
of the per-part means, the same for every part."""

PAPER_ARTIMAGE: dict[str, Paper] = {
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
"""DICArt's own rows (Table 1)."""

PAPER_BASELINES: dict[str, tuple[str, dict[str, Paper]]] = {
    "ancsh": (
        "A-NCSH",
        {
            "drawer": {"rotation_deg": (2.8, 3.9), "translation_m": (0.045, 0.157)},
            "laptop": {"rotation_deg": [5.3, 5.4]},
        },
    ),
    "genpose": (
        "GenPose",
        {
            "drawer": {"rotation_deg": [4.3, 4.3, 4.3, 4.3], "translation_m": (0.125, 0.166)},
            "laptop": {"rotation_deg": [5.3, 6.1]},
        },
    ),
}
"""The paper's Table 1 rows of the baselines apeloop ships, by estimator name: (method, rows)."""

PAPER_CONTINUOUS_ABLATION = {"drawer": {"rotation_deg": 3.1, "translation_m": 0.143}}
"""Table 2 (I-II): DICArt with its discrete diffusion replaced by a continuous one (drawer, mean
over the parts; 1.7 deg / 0.072 m with the discrete one in the same table). ``genpose`` is
apeloop's version of that ablation; its accuracy table quotes the row under the GenPose one."""


def paper_rows(estimator: str, category: str) -> tuple[str, Paper] | None:
    """The paper's method and rows a run of ``estimator`` (a spec, ``name:options``) is set
    against for ``category``: the baseline's own row for a shipped baseline, else DICArt's."""
    name = estimator.split(":", 1)[0]
    if name in PAPER_BASELINES:
        method, rows = PAPER_BASELINES[name]
        return (method, rows[category]) if category in rows else None
    return ("DICArt", PAPER_ARTIMAGE[category]) if category in PAPER_ARTIMAGE else None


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


def _row(name: str, kind: str, stats: MetricSummary, paper: Paper, key: str, index: int) -> dict[str, Any]:
    """One row against ``paper[key]``: the mean of part or joint ``index`` (``-`` where the paper
    has none), or a range (``lo-hi``, with no verdict)."""
    values = paper.get(key)
    row = {"item": name, "error": kind, "mean": stats.mean, "median": stats.median, "failed": stats.failed}
    if isinstance(values, tuple):
        return row | {"paper_mean": f"{values[0]:g}-{values[1]:g}", "meets": None}
    value = values[index] if values is not None and 0 <= index < len(values) else None
    if value is None:
        return row | {"paper_mean": "-", "meets": None}
    meets = stats.mean is not None and stats.failed == 0 and stats.mean <= value
    return row | {"paper_mean": value, "meets": meets}


def compare_to_paper(summary: RunSummary) -> list[dict[str, Any]]:
    """Rows (part or joint, error kind, mean, median, paper mean, meets) for one run's summary,
    against the paper's row of the run's method (:func:`paper_rows`); empty when the paper has no
    numbers for the run's category and method."""
    category = _category_of_task(summary.task)
    found = None if category is None else paper_rows(summary.estimator, category)
    if found is None or category is None:
        return []
    paper, names = found[1], list(CATEGORIES.get(category).parts)
    order = {name: i for i, name in enumerate(names)}
    rows = []
    for part, v in sorted(summary.per_part.items(), key=lambda kv: order.get(kv[0], len(names))):
        i = order.get(part, -1)
        rows.append(_row(part, "rotation (deg)", v["rotation_error_deg"], paper, "rotation_deg", i))
        rows.append(_row(part, "translation (m)", v["translation_error_m"], paper, "translation_m", i))
    for joint, v in sorted(summary.per_joint.items(), key=lambda kv: _joint_index(kv[0], order)):
        j = _joint_index(joint, order)
        rows.append(_row(joint, "axis angle (deg)", v["axis_angle_error_deg"], paper, "axis_deg", j))
        if "axis_distance_m" in paper:
            rows.append(_row(joint, "axis distance (m)", v["axis_distance_error_m"], paper, "axis_distance_m", j))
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
                "meets": None,
            }
        )
    return rows


def to_markdown(summary: RunSummary, rows: list[dict[str, Any]]) -> str:
    """One run's rows as a markdown table (rows without a paper number say ``-`` there)."""

    def f(x: float | None) -> str:
        return "inf" if x is None else f"{x:.4g}"

    def verdict(meets: bool | None) -> str:
        return "-" if meets is None else ("yes" if meets else "no")

    category = _category_of_task(summary.task)
    found = None if category is None else paper_rows(summary.estimator, category)
    method = found[0] if found else "DICArt"
    lines = [
        f"### {summary.task} · {summary.estimator} ({summary.episodes} episodes)",
        "",
        f"| part / joint | error | mean | median | failed | paper: {method} (ArtImage mean) | at least as good |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['item']} | {r['error']} | {f(r['mean'])} | {f(r['median'])} | {r['failed']} | {r['paper_mean']} | {verdict(r['meets'])} |"
        for r in rows
    ]
    if summary.estimator.split(":", 1)[0] == "genpose" and category in PAPER_CONTINUOUS_ABLATION:
        a = PAPER_CONTINUOUS_ABLATION[category]
        lines += [
            "",
            f"The paper's continuous-diffusion ablation of DICArt (Table 2, I-II): {a['rotation_deg']} deg and "
            f"{a['translation_m']} m, mean over the parts.",
        ]
    return "\n".join([*lines, "", POSE_DISTRIBUTION_NOTE])
