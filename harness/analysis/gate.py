"""The CI regression gate behind ``apeloop check``.

A baseline file records a run's success count and per-episode target errors' medians. A new
run fails the gate when

- success dropped: the baseline's success rate lies above the new run's Wilson 95 % upper
  bound, or
- an error grew: the lower end of the new run's bootstrap 95 % interval of the median target
  error exceeds the baseline median by more than ``rel_tol`` (relative) plus ``abs_tol``.

Both tolerances come from the run's own sampling noise, so a small preset is judged as
leniently as its few episodes require and a large one as strictly as its many allow.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from harness.analysis.compare import SENSING_KEYS, config_of, scene_id, scene_of
from harness.eval.config import HarnessError
from harness.eval.records import Run
from harness.metrics.stats import bootstrap_median_ci, wilson_interval

GATED_ERRORS: dict[str, float] = {"rotation_error_deg": 0.5, "translation_error_m": 0.005, "axis_angle_error_deg": 0.5}
"""Metric -> absolute tolerance added to the baseline median (units of the metric)."""


class GateError(HarnessError, ValueError):
    """A baseline file is malformed or belongs to another task or estimator."""


@dataclasses.dataclass(frozen=True)
class Baseline:
    """What a baseline file holds (``apeloop check --write-baseline``).

    Attributes:
        task, estimator: The run it was written from.
        episodes, successes, success_rate: Its success counts.
        median_target_errors: Median target error of each gated metric (+inf allowed).
    """

    task: str
    estimator: str
    episodes: int
    successes: int
    success_rate: float
    median_target_errors: dict[str, float]
    objects: str | None = None
    """The run's objects (:func:`~harness.analysis.compare.scene_id`); None in older baselines."""
    sensing: dict[str, Any] | None = None
    """Its depth noise, viewpoint, points and policy; None in older baselines."""

    @classmethod
    def from_dict(cls, d: Any, where: str = "baseline") -> Baseline:
        """Parse and check a baseline; :class:`GateError` names the file and what is wrong."""
        if not isinstance(d, dict):
            raise GateError(f"{where}: a baseline is a JSON object, got {type(d).__name__}")
        missing = [
            k
            for k in ("task", "estimator", "episodes", "successes", "success_rate", "median_target_errors")
            if k not in d
        ]
        if missing:
            raise GateError(
                f"{where}: not an apeloop baseline (lacks {missing}; write one with apeloop check --write-baseline)"
            )
        rate, errors = d["success_rate"], d["median_target_errors"]
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0.0 <= rate <= 1.0:
            raise GateError(f"{where}: success_rate must be a number in [0, 1], got {rate!r}")
        if not isinstance(errors, dict) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in errors.values()
        ):
            raise GateError(f"{where}: median_target_errors must map metric names to numbers, got {errors!r}")
        objects, sensing = d.get("objects"), d.get("sensing")
        if objects is not None and not isinstance(objects, str):
            raise GateError(f"{where}: objects must be a string, got {objects!r}")
        if sensing is not None and not isinstance(sensing, dict):
            raise GateError(f"{where}: sensing must be an object, got {sensing!r}")
        return cls(
            str(d["task"]),
            str(d["estimator"]),
            int(d["episodes"]),
            int(d["successes"]),
            float(rate),
            dict(errors),
            objects,
            sensing,
        )


@dataclasses.dataclass(frozen=True)
class Violation:
    """One failed check: the metric, the baseline value, the new value and the allowed bound."""

    metric: str
    baseline: float
    current: float
    bound: float

    def __str__(self) -> str:
        return f"{self.metric}: baseline {self.baseline:.4g}, now {self.current:.4g} (allowed {self.bound:.4g}; off by {abs(self.current - self.bound):.4g})"


def make_baseline(run: Run) -> dict[str, Any]:
    """A baseline file's content for ``run``."""
    return {
        "task": run.summary.task,
        "estimator": run.summary.estimator,
        "episodes": run.summary.episodes,
        "successes": run.summary.successes,
        "success_rate": run.summary.success_rate,
        "median_target_errors": {k: run.median_target_error(k) for k in GATED_ERRORS},
        "objects": scene_id(run),
        "sensing": _sensing(run),
    }


def _sensing(run: Run) -> dict[str, Any]:
    """What the run's estimator saw and its robot did on its objects (the config's keys)."""
    c = config_of(run)
    return {k: c.get(k) for k in SENSING_KEYS}


def check(run: Run, baseline: Baseline, rel_tol: float = 0.10) -> list[Violation]:
    """The violations of ``run`` against ``baseline`` (empty: the gate passes)."""
    for key in ("task", "estimator"):
        if getattr(baseline, key) != getattr(run.summary, key):
            raise GateError(
                f"baseline is for {key} {getattr(baseline, key)!r}, the run is {getattr(run.summary, key)!r}"
            )
    if baseline.objects is not None and baseline.objects != scene_id(run):
        raise GateError(
            f"baseline is for other objects ({baseline.objects}), the run shows {scene_id(run)} ({scene_of(run)}); "
            "write a baseline from a run on these objects"
        )
    if baseline.sensing is not None and baseline.sensing != _sensing(run):
        changed = {k: [baseline.sensing.get(k), v] for k, v in _sensing(run).items() if baseline.sensing.get(k) != v}
        raise GateError(
            "baseline was written under other sensing ("
            + ", ".join(f"{k} {u!r} -> {v!r}" for k, (u, v) in changed.items())
            + "); write a baseline from a run of this setting"
        )
    out: list[Violation] = []
    n, wins = run.summary.episodes, run.summary.successes
    _, hi = wilson_interval(wins, n)
    if baseline.success_rate > hi:
        out.append(Violation("success_rate", baseline.success_rate, wins / n, hi))
    for key, abs_tol in GATED_ERRORS.items():
        base = baseline.median_target_errors.get(key)
        if base is None or not math.isfinite(base):
            continue
        values = run.target_errors(key)
        lo, _ = bootstrap_median_ci(values)
        bound = base * (1 + rel_tol) + abs_tol
        if lo > bound:
            out.append(Violation(f"median {key}", base, float(np.median(values)), bound))
    return out
