"""Episode records and run summaries: typed, versioned, and read back by one reader.

``episodes.jsonl`` holds one :class:`EpisodeRecord` per line, appended as episodes finish.
:func:`scan_records`, the only reader, keeps the file's valid prefix, drops a torn last line (a
killed run leaves at most one) and duplicate seeds (keeping the first), and says so. ``summary.json`` holds a :class:`RunSummary` whose
provenance carries :data:`SCHEMA_VERSION`; a newer schema than this code knows is refused.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.contract.errors import ContractError
from harness.contract.types import ArticulationEstimate
from harness.eval.jsonfiles import ResultsError, jsonable
from harness.metrics.pose import ArticulationErrors, articulation_errors

SCHEMA_VERSION = 1
"""Version of the record and summary layout; bump it with a reader for the old one."""


HARNESS_FAILURES: tuple[str, ...] = (
    "bad_observation",
    "estimator_failure",
    "estimator_timeout",
    "worker_crashed",
    "worker_timeout",
    "sim_unstable",
)
"""Failure classes the harness assigns itself (``sim_unstable``: the task's ``info["unstable"]``,
a physics blow-up); the policy's own classes come beside them."""

_ALWAYS = ("seed", "success", "failure", "error", "timing")
_OPTIONAL = (
    "instance",
    "target_part",
    "success_amount",
    "ground_truth",
    "camera_extrinsics",
    "visible_ratio",
    "estimate",
    "errors",
    "plan",
    "trace",
    "steps",
    "progress",
    "previous_attempts",
)


def _with_front_errors(
    errors: ArticulationErrors | None, estimate: ArticulationEstimate | None, gt: ArticulationEstimate | None
) -> ArticulationErrors | None:
    """``errors`` with the parts' front errors filled in from the record's own estimate and ground
    truth where a record written before they were measured lacks them (every other error kept)."""
    if (
        errors is None
        or estimate is None
        or gt is None
        or all(e.front_error_m is not None for e in errors.parts.values())
    ):
        return errors
    measured = articulation_errors(estimate, gt).parts
    parts = {
        k: e
        if e.front_error_m is not None or k not in measured
        else dataclasses.replace(e, front_error_m=measured[k].front_error_m)
        for k, e in errors.parts.items()
    }
    return ArticulationErrors(parts, errors.joints)


@dataclasses.dataclass(frozen=True)
class EpisodeRecord:
    """Everything one episode produced.

    Attributes:
        seed: The episode seed.
        success: The task's verdict, and no failure class assigned.
        failure: Failure class (:data:`HARNESS_FAILURES` or the policy's), None on success.
        error: The failure's message, if any.
        timing: Seconds spent: ``estimate_s``, ``policy_s``, ``sim_s``, ``episode_s``.
        instance: Object instance id (None when the worker died before the reset).
        target_part: The part to open.
        success_amount: How far (m or rad) the target had to open: the task's rule for this object.
        ground_truth: Ground truth at the observation, world frame.
        camera_extrinsics: (4, 4) world-to-camera of the observation.
        visible_ratio: Visible ratio of every part (see :mod:`tasks.points`).
        estimate: The estimate, world frame (None when there was none).
        errors: Errors of the estimate against the ground truth.
        plan: The policy's plan, as it describes it.
        trace: Per control step: ``tcp`` (S, 3) positions and the target's ``progress`` (S,).
        steps: Control steps played.
        progress: The target's motion from its initial state at the end (m or rad).
        previous_attempts: Earlier attempts of this episode (``--retry``): seed, failure,
            error and timing of each.
        diagnostics: The policy's diagnostics (stored at the record's top level).
    """

    seed: int
    success: bool
    failure: str | None
    error: str | None
    timing: Mapping[str, float]
    instance: str | None = None
    target_part: str | None = None
    success_amount: float | None = None
    ground_truth: ArticulationEstimate | None = None
    camera_extrinsics: NDArray[np.float64] | None = None
    visible_ratio: Mapping[str, float] | None = None
    estimate: ArticulationEstimate | None = None
    errors: ArticulationErrors | None = None
    plan: Mapping[str, Any] | None = None
    trace: Mapping[str, Sequence[Any]] | None = None
    steps: int | None = None
    progress: float | None = None
    previous_attempts: Sequence[Mapping[str, Any]] | None = None
    diagnostics: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        clash = sorted(set(self.diagnostics) & {*_ALWAYS, *_OPTIONAL})
        if clash:
            raise ResultsError(f"diagnostics {clash} would overwrite the episode record's own fields; rename them")

    def target_error(self, key: str) -> float:
        """The error ``key`` on the target part (rotation, translation, front) or its joint (axis,
        state); +inf when there is no estimate or no such value, nan for a front error in a
        record written before it was measured."""
        if self.errors is None or self.target_part is None:
            return math.inf
        if key in ("rotation_error_deg", "translation_error_m", "front_error_m"):
            part = self.errors.parts.get(self.target_part)
            if part is None:
                return math.inf
            value = getattr(part, key)
            return math.nan if value is None else float(value)
        joint = self.errors.joints.get(self.target_part)
        value = None if joint is None else getattr(joint, key)
        return math.inf if value is None else float(value)

    def to_dict(self) -> dict[str, Any]:
        """The JSON layout of ``episodes.jsonl`` (absent sections are left out)."""
        out: dict[str, Any] = {k: getattr(self, k) for k in _ALWAYS}
        for key in _OPTIONAL:
            value = getattr(self, key)
            if value is None:
                continue
            if isinstance(value, ArticulationEstimate | ArticulationErrors):
                value = value.to_dict()
            out[key] = value
        out.update(self.diagnostics)
        return jsonable(out)  # type: ignore[no-any-return]

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EpisodeRecord:
        """Parse and check one record; :class:`ResultsError` names what is wrong."""
        if not isinstance(d, Mapping):
            raise ResultsError(f"an episode record is a JSON object, got {type(d).__name__}")
        missing = [k for k in _ALWAYS if k not in d]
        if missing:
            raise ResultsError(f"episode record lacks {missing}")
        if isinstance(d["seed"], bool) or not isinstance(d["seed"], int) or not isinstance(d["success"], bool):
            raise ResultsError(f"episode record has a bad seed or success: {d['seed']!r}, {d['success']!r}")
        try:
            ground_truth = None if d.get("ground_truth") is None else ArticulationEstimate.from_dict(d["ground_truth"])
            estimate = None if d.get("estimate") is None else ArticulationEstimate.from_dict(d["estimate"])
            errors = None if d.get("errors") is None else ArticulationErrors.from_dict(d["errors"])
            return cls(
                seed=d["seed"],
                success=d["success"],
                failure=d["failure"],
                error=d["error"],
                timing=dict(d["timing"]),
                instance=d.get("instance"),
                target_part=d.get("target_part"),
                success_amount=d.get("success_amount"),
                ground_truth=ground_truth,
                camera_extrinsics=None if d.get("camera_extrinsics") is None else np.asarray(d["camera_extrinsics"]),
                visible_ratio=d.get("visible_ratio"),
                estimate=estimate,
                errors=_with_front_errors(errors, estimate, ground_truth),
                plan=d.get("plan"),
                trace=d.get("trace"),
                steps=d.get("steps"),
                progress=d.get("progress"),
                previous_attempts=d.get("previous_attempts"),
                diagnostics={k: v for k, v in d.items() if k not in _ALWAYS and k not in _OPTIONAL},
            )
        except (KeyError, TypeError, ValueError, ContractError) as exc:
            raise ResultsError(f"episode record of seed {d['seed']} is malformed: {exc!r}") from exc


@dataclasses.dataclass(frozen=True)
class RecordLog:
    """What :func:`scan_records` found in an ``episodes.jsonl``.

    Attributes:
        records: The valid records, in file order, one per seed.
        valid_bytes: Length of the file's valid prefix (everything but a torn last line).
        torn_tail: Whether a torn last line was dropped.
        duplicates: Seeds that appeared more than once (later copies dropped).
    """

    records: list[EpisodeRecord]
    valid_bytes: int
    torn_tail: bool
    duplicates: list[int]

    def notes(self, path: Path) -> list[str]:
        """One line per thing that was dropped, naming the file."""
        out = [f"{path}: dropped a torn last line (an interrupted write)"] if self.torn_tail else []
        if self.duplicates:
            out.append(f"{path}: dropped later copies of {len(self.duplicates)} seeds: {self.duplicates[:10]}")
        return out


def scan_records(path: Path) -> RecordLog:
    """Read ``episodes.jsonl``; a missing file holds no records.

    Every record is written as one line with its newline, so a last line without a newline is
    an interrupted write: it is dropped (its episode runs again on resume).

    Raises:
        ResultsError: a complete line is not a valid record (file and line named).
    """
    if not path.exists():
        return RecordLog([], 0, False, [])
    data = path.read_bytes()
    *lines, tail = data.split(b"\n")  # tail: whatever follows the last newline
    records: list[EpisodeRecord] = []
    seen: set[int] = set()
    duplicates: list[int] = []
    for i, raw in enumerate(lines):
        if not raw.strip():
            continue
        try:
            record = EpisodeRecord.from_dict(json.loads(raw))
        except (json.JSONDecodeError, UnicodeDecodeError, ResultsError) as exc:
            raise ResultsError(f"{path}:{i + 1}: not a valid episode record ({exc})") from None
        if record.seed in seen:
            duplicates.append(record.seed)
            continue
        seen.add(record.seed)
        records.append(record)
    return RecordLog(records, len(data) - len(tail), bool(tail.strip()), duplicates)


@dataclasses.dataclass(frozen=True)
class MetricSummary:
    """Mean and median of one metric over a run (see :func:`harness.metrics.summarize`)."""

    mean: float | None
    median: float | None
    n: int
    failed: int

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> MetricSummary:
        return cls(d["mean"], d["median"], int(d["n"]), int(d["failed"]))


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """The aggregates of a run (``summary.json``).

    Attributes:
        task, estimator: What ran.
        episodes, successes, success_rate: Counts and their ratio.
        success_ci95: Wilson 95 % interval of the success rate.
        failures: Episodes per failure class.
        estimator_failures: Episodes whose estimator raised, died, timed out or returned an
            invalid estimate.
        metrics: Summaries over every part (rotation, translation) and joint (axis angle,
            state; axis distance over revolute joints).
        all_parts_5deg_5cm: Share of episodes with every part within 5 deg and 5 cm.
        per_part: Part -> rotation and translation summaries.
        per_joint: Joint (child part) -> axis angle, axis distance and state summaries.
        timing: Median seconds per episode of each timing key.
        provenance: Resolved configuration, seeds, revision, versions, schema version.
    """

    task: str
    estimator: str
    episodes: int
    successes: int
    success_rate: float
    success_ci95: tuple[float, float]
    failures: Mapping[str, int]
    estimator_failures: int
    metrics: Mapping[str, MetricSummary]
    all_parts_5deg_5cm: float
    per_part: Mapping[str, Mapping[str, MetricSummary]]
    per_joint: Mapping[str, Mapping[str, MetricSummary]]
    timing: Mapping[str, float | None]
    provenance: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """The JSON layout of ``summary.json``."""

        def ms(m: MetricSummary) -> dict[str, Any]:
            return dataclasses.asdict(m)

        return jsonable(
            {
                "task": self.task,
                "estimator": self.estimator,
                "episodes": self.episodes,
                "successes": self.successes,
                "success_rate": self.success_rate,
                "success_ci95": list(self.success_ci95),
                "failures": dict(self.failures),
                "estimator_failures": self.estimator_failures,
                "metrics": {
                    **{k: ms(v) for k, v in self.metrics.items()},
                    "all_parts_5deg_5cm": self.all_parts_5deg_5cm,
                },
                "per_part": {p: {k: ms(v) for k, v in d.items()} for p, d in self.per_part.items()},
                "per_joint": {j: {k: ms(v) for k, v in d.items()} for j, d in self.per_joint.items()},
                "timing": dict(self.timing),
                "provenance": dict(self.provenance),
            }
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "summary") -> RunSummary:
        """Parse and check a summary; :class:`ResultsError` names what is wrong."""
        if not isinstance(d, Mapping):
            raise ResultsError(f"{where}: expected a JSON object, got {type(d).__name__}")
        provenance = d.get("provenance", {})
        version = provenance.get("schema_version", 1) if isinstance(provenance, Mapping) else 1
        if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
            raise ResultsError(
                f"{where}: schema version {version!r} is unknown to this apeloop (it reads 1 to {SCHEMA_VERSION});"
                " read it with the apeloop that wrote it"
            )
        try:
            metrics = dict(d["metrics"])
            return cls(
                task=str(d["task"]),
                estimator=str(d["estimator"]),
                episodes=int(d["episodes"]),
                successes=int(d["successes"]),
                success_rate=float(d["success_rate"]),
                success_ci95=(float(d["success_ci95"][0]), float(d["success_ci95"][1])),
                failures={str(k): int(v) for k, v in d["failures"].items()},
                estimator_failures=int(d["estimator_failures"]),
                all_parts_5deg_5cm=float(metrics.pop("all_parts_5deg_5cm")),
                metrics={k: MetricSummary.from_dict(v) for k, v in metrics.items()},
                per_part={p: {k: MetricSummary.from_dict(v) for k, v in m.items()} for p, m in d["per_part"].items()},
                per_joint={j: {k: MetricSummary.from_dict(v) for k, v in m.items()} for j, m in d["per_joint"].items()},
                timing=dict(d["timing"]),
                provenance=dict(d.get("provenance", {})),
            )
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise ResultsError(f"{where}: not an apeloop run summary ({exc!r})") from exc


@dataclasses.dataclass(frozen=True)
class Run:
    """One ``apeloop eval`` output directory, read back."""

    path: Path
    summary: RunSummary
    records: list[EpisodeRecord]
    notes: tuple[str, ...] = ()
    """What reading it dropped (a torn last line, later copies of a seed), one line each."""

    @property
    def label(self) -> str:
        return f"{self.summary.task} / {self.summary.estimator}"

    def by_seed(self) -> dict[int, EpisodeRecord]:
        return {r.seed: r for r in self.records}

    def target_errors(self, key: str) -> list[float]:
        """Every episode's target error ``key`` (+inf for a failed estimate)."""
        return [r.target_error(key) for r in self.records]

    def median_target_error(self, key: str) -> float:
        """Median over episodes of the target error ``key`` (+inf counts); nan for no episodes."""
        values = self.target_errors(key)
        return float(np.median(values)) if values else math.nan
