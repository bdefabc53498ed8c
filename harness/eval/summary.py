"""A run's aggregates, computed once from its episode records."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from harness.eval.config import EvalConfig
from harness.eval.records import EpisodeRecord, MetricSummary, RunSummary
from harness.metrics.stats import summarize, wilson_interval

PART_METRICS = ("rotation_error_deg", "translation_error_m", "front_error_m")
JOINT_METRICS = ("axis_angle_error_deg", "axis_distance_error_m", "state_error")
TIMING_KEYS = ("estimate_s", "policy_s", "sim_s", "episode_s")
NOT_APPLICABLE = MetricSummary(None, None, 0, 0)
"""A metric a joint does not have (a prismatic axis has no position, so no axis distance)."""


def _summary(values: Sequence[float | None]) -> MetricSummary:
    return MetricSummary.from_dict(summarize(values))


def _run_names(records: Sequence[EpisodeRecord]) -> tuple[list[str], list[str], list[str]]:
    """The parts, joints (by child) and revolute joints of every object of a run, in the order
    they first appear (each object's parent first)."""
    parts: dict[str, None] = {}
    joints: dict[str, None] = {}
    revolute: dict[str, None] = {}
    for r in records:
        if r.ground_truth is None:
            continue
        parts.update(dict.fromkeys(p.name for p in r.ground_truth.parts))
        joints.update(dict.fromkeys(j.child for j in r.ground_truth.joints))
        revolute.update(dict.fromkeys(j.child for j in r.ground_truth.joints if j.type == "revolute"))
    return list(parts), list(joints), list(revolute)


def summarize_run(records: Sequence[EpisodeRecord], config: EvalConfig, provenance: Mapping[str, Any]) -> RunSummary:
    """Aggregate a run's records. Every episode counts in every metric of the parts and joints its
    object has: an episode without an estimate (or without one of its parts or joints in it) is a
    failed value, never dropped. A run over mixed objects (one- and three-drawer cabinets) names
    the union of their parts; a part is scored in the episodes whose object has it. An episode
    that recorded no ground truth (a worker that died before the reset) fails in every part."""
    n = len(records)
    wins = sum(r.success for r in records)
    parts, joints, revolute = _run_names(records)

    def own_parts(r: EpisodeRecord) -> Sequence[str]:
        return parts if r.ground_truth is None else [p.name for p in r.ground_truth.parts]

    def own_joints(r: EpisodeRecord) -> Sequence[str]:
        return joints if r.ground_truth is None else [j.child for j in r.ground_truth.joints]

    def part_values(name: str, key: str) -> list[float | None]:
        out: list[float | None] = []
        for r in records:
            if name in own_parts(r):
                e = None if r.errors is None else r.errors.parts.get(name)
                if e is not None and getattr(e, key) is None:
                    continue  # a record from before the metric existed: not measured, not failed
                out.append(None if e is None else float(getattr(e, key)))
        return out

    def joint_values(name: str, key: str) -> list[float | None]:
        out: list[float | None] = []
        for r in records:
            if name in own_joints(r):
                e = None if r.errors is None else r.errors.joints.get(name)
                out.append(None if e is None else getattr(e, key))
        return out

    def pooled(names: Sequence[str], values: Callable[[str, str], list[float | None]], key: str) -> MetricSummary:
        return _summary([v for name in names for v in values(name, key)])

    def all_parts_ok(r: EpisodeRecord) -> bool:
        errs = r.errors
        return errs is not None and all(p in errs.parts and errs.parts[p].within_5deg_5cm for p in own_parts(r))

    failures = Counter(r.failure for r in records if r.failure)
    lo, hi = wilson_interval(wins, n)
    return RunSummary(
        task=config.task,
        estimator=config.estimator,
        episodes=n,
        successes=wins,
        success_rate=wins / n if n else 0.0,
        success_ci95=(lo, hi),
        failures=dict(failures),
        estimator_failures=failures.get("estimator_failure", 0) + failures.get("estimator_timeout", 0),
        metrics={
            "rotation_error_deg": pooled(parts, part_values, "rotation_error_deg"),
            "translation_error_m": pooled(parts, part_values, "translation_error_m"),
            "front_error_m": pooled(parts, part_values, "front_error_m"),
            "axis_angle_error_deg": pooled(joints, joint_values, "axis_angle_error_deg"),
            "axis_distance_error_m": pooled(revolute, joint_values, "axis_distance_error_m"),
            "state_error": pooled(joints, joint_values, "state_error"),
        },
        all_parts_5deg_5cm=float(np.mean([all_parts_ok(r) for r in records])) if records else 0.0,
        per_part={p: {k: _summary(part_values(p, k)) for k in PART_METRICS} for p in parts},
        per_joint={
            j: {
                k: NOT_APPLICABLE
                if k == "axis_distance_error_m" and j not in revolute
                else _summary(joint_values(j, k))
                for k in JOINT_METRICS
            }
            for j in joints
        },
        timing={k: float(np.median([r.timing[k] for r in records])) if records else None for k in TIMING_KEYS},
        provenance=dict(provenance),
    )
