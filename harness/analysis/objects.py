"""Results per object of a run over a collection of user objects (``apeloop eval --asset DIR``
where ``DIR`` holds several objects): for each object its episodes drew, success with its
Wilson 95 % interval, failure classes and the target part's median errors.

Read from the episode records alone (each names its ``instance``), so the breakdown needs
nothing the run did not write and works on any run, resumed or not.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from typing import Any

from harness.analysis.compare import run_label
from harness.eval.records import EpisodeRecord, Run
from harness.metrics.stats import summarize, wilson_interval

USER_OBJECT_PREFIX = "urdf/"
"""How the instance ids of user objects begin (``urdf/<directory name>``)."""
NO_OBJECT = "(none recorded)"
"""The row of episodes that recorded no object (their worker died before the reset)."""
TARGET_ERRORS = ("rotation_error_deg", "translation_error_m")


def spans_user_objects(run: Run) -> bool:
    """Whether ``run``'s episodes drew several user objects: only then is it broken down per
    object (a procedural run's instances are too many, and one object needs no breakdown)."""
    ids = {r.instance for r in run.records if r.instance is not None}
    return len(ids) >= 2 and all(i.startswith(USER_OBJECT_PREFIX) for i in ids)


def _median_target_error(records: list[EpisodeRecord], key: str) -> float | None:
    """Median of the target part's error ``key``; an episode without one counts as +inf, as in
    the run's summary (:func:`harness.metrics.stats.summarize`)."""
    values = [r.target_error(key) for r in records]
    median = summarize([v if math.isfinite(v) else None for v in values])["median"]
    return None if median is None else float(median)


def object_breakdown(run: Run) -> list[dict[str, Any]]:
    """One row per object, by instance id, then :data:`NO_OBJECT` if any episode recorded none.

    Returns:
        Rows of ``object``, ``episodes``, ``successes``, ``success_rate``, ``ci95`` (Wilson),
        ``failures`` (class -> episodes, sorted by class) and the median target errors
        :data:`TARGET_ERRORS` (None for no episode; +inf when most had no estimate).
    """
    groups: dict[str, list[EpisodeRecord]] = {}
    for r in run.records:
        groups.setdefault(NO_OBJECT if r.instance is None else r.instance, []).append(r)
    order = sorted(k for k in groups if k != NO_OBJECT) + ([NO_OBJECT] if NO_OBJECT in groups else [])
    rows = []
    for name in order:
        records = groups[name]
        wins = sum(r.success for r in records)
        row: dict[str, Any] = {
            "object": name,
            "episodes": len(records),
            "successes": wins,
            "success_rate": wins / len(records),
            "ci95": wilson_interval(wins, len(records)),
            "failures": dict(sorted(Counter(r.failure for r in records if r.failure).items())),
        }
        row.update({key: _median_target_error(records, key) for key in TARGET_ERRORS})
        rows.append(row)
    return rows


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else ("inf" if x == math.inf else f"{x:.4g}")


def failure_words(counts: Mapping[str, int]) -> str:
    """Failure classes in the given order as ``missed_grasp 2, timeout 1`` (``-`` for none)."""
    return ", ".join(f"{c} {n}" for c, n in counts.items()) or "-"


def objects_markdown(runs: list[Run]) -> list[str]:
    """The report's section on the runs that :func:`spans_user_objects`; empty when none does."""
    chosen = [r for r in runs if spans_user_objects(r)]
    if not chosen:
        return []
    md = [
        "## Success per object",
        "",
        "Runs over a collection of user objects: each episode drew one object from its seed. Target errors "
        "are medians over the object's episodes (an episode without an estimate counts as +inf).",
        "",
        "| task | estimator | object | episodes | success | 95 % CI | failures | target rotation median (deg) "
        "| target translation median (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for run in chosen:
        for row in object_breakdown(run):
            lo, hi = row["ci95"]
            failures = failure_words(row["failures"])
            md.append(
                f"| {run.summary.task} | {run_label(run)} | {row['object']} | {row['episodes']} | "
                f"{row['success_rate']:.3f} | {lo:.3f}-{hi:.3f} | {failures} | "
                f"{_fmt(row['rotation_error_deg'])} | {_fmt(row['translation_error_m'])} |"
            )
    return [*md, ""]
