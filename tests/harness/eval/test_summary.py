"""summarize_run on synthetic runs: every episode counts in every metric, a failed estimate is a
failed value (+inf in the medians), never a dropped one."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from harness.contract import ArticulationEstimate, Joint, Part
from harness.contract.geometry import make_pose
from harness.eval.config import EvalConfig
from harness.eval.records import EpisodeRecord, MetricSummary
from harness.eval.summary import summarize_run
from harness.metrics import ArticulationErrors, JointErrors, PartErrors, wilson_interval

pytestmark = pytest.mark.unit

INF = math.inf
CONFIG = EvalConfig("OpenDrawer-v2", "noisy-oracle:trans_m=0.01", episodes=6)


def _gt() -> ArticulationEstimate:
    """A root, a drawer on a prismatic joint and a lid on a revolute one."""
    return ArticulationEstimate(
        "mixed",
        (
            Part("body", np.eye(4), [0.2, 0.2, 0.3]),
            Part("drawer_0", make_pose(None, [0.1, 0.0, 0.2]), [0.2, 0.2, 0.05]),
            Part("lid", make_pose(None, [0.0, 0.0, 0.3]), [0.2, 0.2, 0.01]),
        ),
        (
            Joint("body", "drawer_0", "prismatic", [1, 0, 0], [0.1, 0, 0.2], 0.0, [0, 0.3]),
            Joint("body", "lid", "revolute", [0, 1, 0], [0, 0, 0.3], 0.0, [0, 2.0]),
        ),
    )


def _timing(x: float) -> dict[str, float]:
    return {"estimate_s": x, "policy_s": 2 * x, "sim_s": 3 * x, "episode_s": 6 * x}


def _rec(
    seed: int, success: bool, failure: str | None, errors: ArticulationErrors | None, gt: bool = True, t: float = 1.0
) -> EpisodeRecord:
    return EpisodeRecord(
        seed,
        success,
        failure,
        None,
        _timing(t),
        target_part="drawer_0",
        ground_truth=_gt() if gt else None,
        errors=errors,
    )


def _errors(
    parts: dict[str, tuple[float, float]], joints: dict[str, tuple[float, float | None, float]]
) -> ArticulationErrors:
    return ArticulationErrors(
        {k: PartErrors(*v) for k, v in parts.items()}, {k: JointErrors(*v) for k, v in joints.items()}
    )


def _run() -> list[EpisodeRecord]:
    both = {"drawer_0": (1.0, None, 0.01), "lid": (2.0, 0.004, 0.05)}
    return [
        # a worker died before the reset: no ground truth, no estimate
        _rec(15, False, "worker_crashed", None, gt=False, t=9.0),
        # every part within 5 deg / 5 cm
        _rec(10, True, None, _errors({"body": (1.0, 0.01), "drawer_0": (2.0, 0.02), "lid": (3.0, 0.03)}, both), t=1.0),
        # one part of one episode outside (the lid's rotation)
        _rec(
            11,
            False,
            "missed_handle",
            _errors({"body": (1.0, 0.01), "drawer_0": (2.0, 0.02), "lid": (6.0, 0.01)}, both),
            t=2.0,
        ),
        # the estimator failed: no errors at all
        _rec(12, False, "estimator_failure", None, t=3.0),
        # the estimate lacks the drawer and its joint
        _rec(13, True, None, _errors({"body": (0.5, 0.005), "lid": (1.0, 0.001)}, {"lid": (0.5, 0.002, 0.01)}), t=4.0),
        # exactly at both thresholds: within (inclusive)
        _rec(14, True, None, _errors({p: (5.0, 0.05) for p in ("body", "drawer_0", "lid")}, both), t=5.0),
    ]


def _expected(values: list[float | None]) -> MetricSummary:
    """The summary written out by hand: mean over the valid values, +inf for each failure in the median."""
    valid = [v for v in values if v is not None]
    ranked = sorted(valid + [INF] * (len(values) - len(valid)))
    n = len(ranked)
    median = None if not n else (ranked[n // 2] if n % 2 else (ranked[n // 2 - 1] + ranked[n // 2]) / 2)
    return MetricSummary(sum(valid) / len(valid) if valid else None, median, len(valid), len(values) - len(valid))


def _approx(m: MetricSummary) -> Any:
    return (pytest.approx(m.mean), m.median if m.median in (None, INF) else pytest.approx(m.median), m.n, m.failed)


def _same(got: MetricSummary, want: MetricSummary) -> None:
    assert (got.mean, got.median, got.n, got.failed) == _approx(want)


def test_success_counts_and_failure_classes() -> None:
    s = summarize_run(_run(), CONFIG, {"seeds": [10, 11, 12, 13, 14, 15]})
    assert (s.task, s.estimator) == ("OpenDrawer-v2", "noisy-oracle:trans_m=0.01")
    assert s.episodes == 6 and s.successes == 3 and s.success_rate == 0.5
    assert s.success_ci95 == wilson_interval(3, 6)
    assert s.failures == {"worker_crashed": 1, "missed_handle": 1, "estimator_failure": 1}
    assert s.estimator_failures == 1
    assert s.provenance == {"seeds": [10, 11, 12, 13, 14, 15]}
    assert s.timing == {"estimate_s": 3.5, "policy_s": 7.0, "sim_s": 10.5, "episode_s": 21.0}  # medians of 9, 1..5


def test_all_parts_within_counts_every_episode() -> None:
    """Two of six episodes have every part within 5 deg / 5 cm: one part out, a missing part, a
    failed estimate and a crashed worker all count as not within."""
    s = summarize_run(_run(), CONFIG, {})
    assert s.all_parts_5deg_5cm == pytest.approx(2 / 6)
    # the same run without its failures: the two good episodes out of three with estimates of every part
    kept = [r for r in _run() if r.seed in (10, 11, 14)]
    assert summarize_run(kept, CONFIG, {}).all_parts_5deg_5cm == pytest.approx(2 / 3)
    # a lid just outside in translation only
    r = _rec(20, True, None, _errors({"body": (0.0, 0.0), "drawer_0": (0.0, 0.0), "lid": (0.0, 0.0501)}, {}))
    assert summarize_run([r], CONFIG, {}).all_parts_5deg_5cm == 0.0
    r = _rec(21, True, None, _errors({"body": (0.0, 0.0), "drawer_0": (0.0, 0.0), "lid": (0.0, 0.05)}, {}))
    assert summarize_run([r], CONFIG, {}).all_parts_5deg_5cm == 1.0


def test_per_part_metrics_count_failed_estimates() -> None:
    s = summarize_run(_run(), CONFIG, {})
    rot = {
        "body": [None, 1.0, 1.0, None, 0.5, 5.0],
        "drawer_0": [None, 2.0, 2.0, None, None, 5.0],
        "lid": [None, 3.0, 6.0, None, 1.0, 5.0],
    }
    trans = {
        "body": [None, 0.01, 0.01, None, 0.005, 0.05],
        "drawer_0": [None, 0.02, 0.02, None, None, 0.05],
        "lid": [None, 0.03, 0.01, None, 0.001, 0.05],
    }
    assert set(s.per_part) == {"body", "drawer_0", "lid"}
    for part in rot:
        _same(s.per_part[part]["rotation_error_deg"], _expected(rot[part]))
        _same(s.per_part[part]["translation_error_m"], _expected(trans[part]))
    assert (
        s.per_part["drawer_0"]["rotation_error_deg"].failed == 3 and s.per_part["drawer_0"]["rotation_error_deg"].n == 3
    )
    # pooled over every part and episode
    _same(s.metrics["rotation_error_deg"], _expected([v for p in rot for v in rot[p]]))
    _same(s.metrics["translation_error_m"], _expected([v for p in trans for v in trans[p]]))
    assert s.metrics["rotation_error_deg"].n + s.metrics["rotation_error_deg"].failed == 18


def test_per_joint_metrics_count_failed_estimates() -> None:
    s = summarize_run(_run(), CONFIG, {})
    angle = {"drawer_0": [None, 1.0, 1.0, None, None, 1.0], "lid": [None, 2.0, 2.0, None, 0.5, 2.0]}
    state = {"drawer_0": [None, 0.01, 0.01, None, None, 0.01], "lid": [None, 0.05, 0.05, None, 0.01, 0.05]}
    lid_distance = [None, 0.004, 0.004, None, 0.002, 0.004]
    assert set(s.per_joint) == {"drawer_0", "lid"}
    for j in angle:
        _same(s.per_joint[j]["axis_angle_error_deg"], _expected(angle[j]))
        _same(s.per_joint[j]["state_error"], _expected(state[j]))
    _same(s.per_joint["lid"]["axis_distance_error_m"], _expected(lid_distance))
    _same(s.metrics["axis_angle_error_deg"], _expected(angle["drawer_0"] + angle["lid"]))
    _same(s.metrics["state_error"], _expected(state["drawer_0"] + state["lid"]))
    # the axis distance is pooled over revolute joints only: a prismatic axis has no position
    _same(s.metrics["axis_distance_error_m"], _expected(lid_distance))


def test_a_run_whose_estimates_mostly_failed_has_infinite_medians() -> None:
    records = [_rec(i, False, "estimator_failure", None) for i in range(3)] + _run()[1:3]
    s = summarize_run(records, CONFIG, {})
    assert s.metrics["rotation_error_deg"].median == INF
    assert s.per_part["lid"]["translation_error_m"] == MetricSummary(pytest.approx(0.02), INF, 2, 3)  # type: ignore[arg-type]
    assert s.metrics["rotation_error_deg"].failed == 9 and s.all_parts_5deg_5cm == pytest.approx(1 / 5)


def test_ground_truth_names_come_from_any_episode() -> None:
    crashed = [_rec(i, False, "worker_crashed", None, gt=False) for i in range(2)]
    s = summarize_run([*crashed, _rec(5, False, "estimator_failure", None)], CONFIG, {})
    assert set(s.per_part) == {"body", "drawer_0", "lid"} and set(s.per_joint) == {"drawer_0", "lid"}
    assert s.metrics["rotation_error_deg"] == MetricSummary(None, INF, 0, 9)
    assert s.all_parts_5deg_5cm == 0.0
    only_crashes = summarize_run(crashed, CONFIG, {})
    assert only_crashes.per_part == {} and only_crashes.per_joint == {}
    assert only_crashes.all_parts_5deg_5cm == 0.0 and only_crashes.successes == 0


def test_an_empty_run() -> None:
    s = summarize_run([], CONFIG, {"note": 1})
    assert s.episodes == 0 and s.successes == 0 and s.success_rate == 0.0 and s.success_ci95 == (0.0, 1.0)
    assert s.all_parts_5deg_5cm == 0.0 and s.failures == {} and s.estimator_failures == 0
    assert s.timing == {"estimate_s": None, "policy_s": None, "sim_s": None, "episode_s": None}
    assert s.metrics["rotation_error_deg"] == MetricSummary(None, None, 0, 0)
    assert s.provenance == {"note": 1}


def test_prismatic_axis_distance_is_not_a_failure() -> None:
    """A prismatic axis has no position: its axis distance is not applicable, not a failure in
    every episode (a bug found here and fixed); a revolute joint's still counts failures."""
    s = summarize_run(_run(), CONFIG, {})
    per = s.per_joint["drawer_0"]
    assert "axis_distance_error_m" not in per or per["axis_distance_error_m"] == MetricSummary(None, None, 0, 0)
    assert s.per_joint["lid"]["axis_distance_error_m"].failed == 2  # the crashed worker and the failed estimate


def test_estimator_failures_count_raised_and_timed_out_estimates() -> None:
    timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}
    failures = ["estimator_failure", "estimator_timeout", "estimator_timeout", "worker_timeout", None]
    records = [EpisodeRecord(i, f is None, f, None, timing) for i, f in enumerate(failures)]
    s = summarize_run(records, CONFIG, {})
    assert s.estimator_failures == 3 and s.failures["estimator_timeout"] == 2


def _cabinet(drawers: int) -> ArticulationEstimate:
    """A cabinet with ``drawers`` stacked drawers, each on a prismatic joint."""
    names = [f"drawer_{i}" for i in range(drawers)]
    return ArticulationEstimate(
        "drawer",
        (
            Part("body", np.eye(4), [0.2, 0.2, 0.3]),
            *(Part(d, make_pose(None, [0.1, 0.0, 0.1 * i]), [0.2, 0.2, 0.05]) for i, d in enumerate(names)),
        ),
        tuple(Joint("body", d, "prismatic", [1, 0, 0], [0.1, 0, 0.1 * i], 0.0, [0, 0.3]) for i, d in enumerate(names)),
    )


def _perfect(seed: int, drawers: int) -> EpisodeRecord:
    """A perfect estimate of a ``drawers``-drawer cabinet: every own part and joint at zero error."""
    gt = _cabinet(drawers)
    errors = _errors({p.name: (0.0, 0.0) for p in gt.parts}, {j.child: (0.0, None, 0.0) for j in gt.joints})
    return EpisodeRecord(seed, True, None, None, _timing(1.0), target_part="drawer_0", ground_truth=gt, errors=errors)


def test_a_mixed_collection_scores_each_episode_on_its_own_parts() -> None:
    """Perfect estimates of 1-, 3- and 3-drawer cabinets: no failed value in any order (the parts
    of the first episode were everyone's once, so a 1-drawer cabinet first failed drawers 1 and 2
    in the others and a 3-drawer one first failed them in the 1-drawer episode)."""
    orders = [[_perfect(0, 1), _perfect(1, 3), _perfect(2, 3)], [_perfect(1, 3), _perfect(2, 3), _perfect(0, 1)]]
    summaries = [summarize_run(records, CONFIG, {}) for records in orders]
    for s in summaries:
        assert sorted(s.per_part) == ["body", "drawer_0", "drawer_1", "drawer_2"]
        assert all(m.failed == 0 for m in s.metrics.values()), s.metrics
        assert s.metrics["rotation_error_deg"].n == 2 + 4 + 4
        assert [s.per_part[p]["rotation_error_deg"].n for p in s.per_part] == [3, 3, 2, 2]
        assert [s.per_joint[j]["state_error"].n for j in s.per_joint] == [3, 2, 2]
        assert s.all_parts_5deg_5cm == 1.0
    assert summaries[0].metrics == summaries[1].metrics and summaries[0].per_part == summaries[1].per_part
    # a crashed worker's episode (no ground truth) still fails in every part of the run
    crashed = EpisodeRecord(9, False, "worker_crashed", None, _timing(1.0))
    s = summarize_run([*orders[0], crashed], CONFIG, {})
    assert [s.per_part[p]["rotation_error_deg"].failed for p in s.per_part] == [1, 1, 1, 1]
    assert s.all_parts_5deg_5cm == pytest.approx(3 / 4)


def test_the_front_error_is_pooled_over_the_records_that_measured_it() -> None:
    """A record written before front errors existed (None) is neither measured nor failed, and the
    records after it still count: the pooled ``front_error_m`` and the part's come from the
    others."""
    old = _rec(0, True, None, _errors({"body": (0.0, 0.0), "drawer_0": (1.0, 0.02), "lid": (1.0, 0.01)}, {}))
    new = [
        _rec(s, True, None, _errors({"body": (0.0, 0.0, 0.0), "drawer_0": (1.0, 0.02, f), "lid": (1.0, 0.01, f)}, {}))
        for s, f in ((1, 0.004), (2, 0.006))
    ]
    summary = summarize_run([old, *new], CONFIG, {})
    front = summary.metrics["front_error_m"]
    assert (front.n, front.failed) == (6, 0) and front.median == pytest.approx(0.004)
    assert summary.per_part["drawer_0"]["front_error_m"].n == 2
    assert summary.per_part["drawer_0"]["front_error_m"].mean == pytest.approx(0.005)
