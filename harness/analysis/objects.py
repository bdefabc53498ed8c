"""Results per object of a run over a collection of user objects (``apeloop eval --asset DIR``
where ``DIR`` holds several objects): for each object its episodes drew, success with its
Wilson 95 % interval, failure classes and the target part's median errors.

Read from the episode records alone (each names its ``instance``), so the breakdown needs
nothing the run did not write and works on any run, resumed or not.

Beside an ``oracle`` run on the same objects (same task, objects and sensing), each estimator's
rate per object is set against the oracle's, its ceiling: an object whose oracle rate lies below
:data:`FEASIBLE_RATE` with 95 % confidence (the upper end of its Wilson interval) is
``policy_infeasible`` (the policy cannot open it even with perfect poses), shown with the
oracle's failure classes and left out of the estimator's rate over the feasible objects, never
averaged in silently; one unlucky episode of a few does not mark an object.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from typing import Any

from harness.analysis.compare import DEFAULTS, SENSING_KEYS, config_of, run_label, scene_id
from harness.eval.records import EpisodeRecord, Run
from harness.metrics.stats import summarize, wilson_interval

USER_OBJECT_PREFIX = "urdf/"
"""How the instance ids of user objects begin (``urdf/<directory name>``)."""
NO_OBJECT = "(none recorded)"
"""The row of episodes that recorded no object (their worker died before the reset)."""
TARGET_ERRORS = ("rotation_error_deg", "translation_error_m", "front_error_m")
FEASIBLE_RATE = 0.95
"""An object whose oracle success rate is below this with 95 % confidence is policy_infeasible."""


def spans_user_objects(run: Run) -> bool:
    """Whether ``run``'s episodes drew several user objects: only then is it broken down per
    object (a procedural run's instances are too many, and one object needs no breakdown)."""
    ids = {r.instance for r in run.records if r.instance is not None}
    return len(ids) >= 2 and all(i.startswith(USER_OBJECT_PREFIX) for i in ids)


def target_error_summary(records: list[EpisodeRecord], key: str) -> dict[str, float | int | None]:
    """Mean and median of the target part's error ``key`` (:func:`harness.metrics.stats.summarize`):
    an episode without one (no estimate) is ``failed``, +inf in the median as in the run's
    summary, and left out of the mean."""
    values = [r.target_error(key) for r in records]
    return summarize([v if math.isfinite(v) else None for v in values])


def _median_target_error(records: list[EpisodeRecord], key: str) -> float | None:
    median = target_error_summary(records, key)["median"]
    return None if median is None else float(median)


def by_object(run: Run) -> list[tuple[str, list[EpisodeRecord]]]:
    """``run``'s records grouped by object: by instance id, then :data:`NO_OBJECT` if any
    episode recorded none."""
    groups: dict[str, list[EpisodeRecord]] = {}
    for r in run.records:
        groups.setdefault(NO_OBJECT if r.instance is None else r.instance, []).append(r)
    order = sorted(k for k in groups if k != NO_OBJECT) + ([NO_OBJECT] if NO_OBJECT in groups else [])
    return [(name, groups[name]) for name in order]


def tally(records: list[EpisodeRecord]) -> dict[str, Any]:
    """``episodes``, ``successes``, ``success_rate``, ``ci95`` (Wilson; (0, 1) for none) and
    ``failures`` (class -> episodes, sorted by class) of some records."""
    wins = sum(r.success for r in records)
    return {
        "episodes": len(records),
        "successes": wins,
        "success_rate": wins / len(records) if records else 0.0,
        "ci95": wilson_interval(wins, len(records)),
        "failures": dict(sorted(Counter(r.failure for r in records if r.failure).items())),
    }


def object_breakdown(run: Run) -> list[dict[str, Any]]:
    """One row per object, in the order of :func:`by_object`.

    Returns:
        Rows of ``object``, the counts of :func:`tally` and the median target errors
        :data:`TARGET_ERRORS` (None for no episode; +inf when most had no estimate).
    """
    return [
        {"object": name, **tally(records), **{key: _median_target_error(records, key) for key in TARGET_ERRORS}}
        for name, records in by_object(run)
    ]


def fmt_number(x: float | None) -> str:
    """A number in a table: ``n/a`` for None, ``inf``, else 4 significant digits."""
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
                f"{fmt_number(row['rotation_error_deg'])} | {fmt_number(row['translation_error_m'])} |"
            )
    return [*md, ""]


def _setting(run: Run) -> tuple[str, str, tuple[Any, ...]]:
    """What must agree for two runs' objects to be compared: task, objects and sensing."""
    c = config_of(run)
    return run.summary.task, scene_id(run), tuple(c.get(k, DEFAULTS[k]) for k in SENSING_KEYS)


def against_oracle(run: Run, oracle: Run) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """``run``'s objects beside ``oracle``'s (a run of the oracle on the same objects).

    Returns:
        Rows of ``object``, ``oracle`` and ``estimator`` ((successes, episodes) each; the
        estimator's is (0, 0) for an object its episodes never drew), ``ratio`` (estimator rate /
        oracle rate; None where the oracle opened none), ``failures`` (the estimator's),
        ``feasible`` and ``oracle_failures``; and the totals over the feasible objects:
        ``estimator`` and ``oracle`` (successes, episodes), ``ratio`` and ``infeasible`` (names).
    """
    mine = {row["object"]: row for row in object_breakdown(run) if row["object"] != NO_OBJECT}
    rows, est, orc, infeasible = [], [0, 0], [0, 0], []
    for o in object_breakdown(oracle):
        if o["object"] == NO_OBJECT:
            continue
        m = mine.get(o["object"], {"successes": 0, "episodes": 0, "failures": {}})
        feasible = o["ci95"][1] >= FEASIBLE_RATE  # not shown to lie below it
        est_rate = m["successes"] / m["episodes"] if m["episodes"] else None
        ratio = None if est_rate is None or o["success_rate"] == 0 else est_rate / o["success_rate"]
        rows.append(
            {
                "object": o["object"],
                "oracle": (o["successes"], o["episodes"]),
                "estimator": (m["successes"], m["episodes"]),
                "ratio": ratio,
                "failures": m["failures"],
                "feasible": feasible,
                "oracle_failures": o["failures"],
            }
        )
        if feasible:
            est[0], est[1] = est[0] + m["successes"], est[1] + m["episodes"]
            orc[0], orc[1] = orc[0] + o["successes"], orc[1] + o["episodes"]
        else:
            infeasible.append(o["object"])
    total_ratio = (est[0] / est[1]) / (orc[0] / orc[1]) if est[1] and orc[0] else None
    return rows, {"estimator": tuple(est), "oracle": tuple(orc), "ratio": total_ratio, "infeasible": infeasible}


def _share(k: int, n: int) -> str:
    return f"{k}/{n}" if n else "-"


def against_oracle_markdown(runs: list[Run]) -> list[str]:
    """The report's section setting each estimator's objects beside the oracle's (see the module
    docstring); empty when no run over user objects has an oracle run beside it."""
    chosen = [r for r in runs if spans_user_objects(r)]
    oracles = {_setting(r): r for r in chosen if r.summary.estimator == "oracle"}
    pairs = [(r, oracles[_setting(r)]) for r in chosen if r.summary.estimator != "oracle" and _setting(r) in oracles]
    if not pairs:
        return []
    md = [
        "## Success per object against the oracle",
        "",
        "The oracle's rate is the ceiling of each object: one whose oracle rate lies below "
        f"{FEASIBLE_RATE:.0%} with 95 % confidence (Wilson) is policy_infeasible (shown with the oracle's failures) "
        "and left out of the totals.",
        "",
        "| task | estimator | object | oracle | estimator | ratio | estimator failures | object |",
        "|---|---|---|---|---|---|---|---|",
    ]
    totals = []
    for run, oracle in pairs:
        rows, total = against_oracle(run, oracle)
        for row in rows:
            status = "feasible" if row["feasible"] else f"policy_infeasible ({failure_words(row['oracle_failures'])})"
            md.append(
                f"| {run.summary.task} | {run_label(run)} | {row['object']} | {_share(*row['oracle'])} | "
                f"{_share(*row['estimator'])} | {fmt_number(row['ratio'])} | {failure_words(row['failures'])} | {status} |"
            )
        (k, n), (ko, no) = total["estimator"], total["oracle"]
        left = ", ".join(total["infeasible"]) or "none"
        totals.append(
            f"- {run.summary.task}, {run_label(run)}: on the feasible objects {_share(k, n)} against the oracle's "
            f"{_share(ko, no)} (ratio {fmt_number(total['ratio'])}); policy_infeasible, left out: {left}"
        )
    return [*md, "", *totals, ""]
