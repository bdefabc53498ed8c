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

from harness.metrics import wilson_interval
from harness.results import Run
from harness.stats import bootstrap_median_ci

GATED_ERRORS: dict[str, float] = {"rotation_error_deg": 0.5, "translation_error_m": 0.005, "axis_angle_error_deg": 0.5}
"""Metric -> absolute tolerance added to the baseline median (units of the metric)."""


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
        "task": run.summary["task"],
        "estimator": run.summary["estimator"],
        "episodes": run.summary["episodes"],
        "successes": run.summary["successes"],
        "success_rate": run.summary["success_rate"],
        "median_target_errors": {
            k: float(np.median([run.target_error(r, k) for r in run.records])) for k in GATED_ERRORS
        },
    }


def check(run: Run, baseline: dict[str, Any], rel_tol: float = 0.10) -> list[Violation]:
    """The violations of ``run`` against ``baseline`` (empty: the gate passes)."""
    for key in ("task", "estimator"):
        if baseline.get(key) != run.summary[key]:
            raise ValueError(f"baseline is for {key} {baseline.get(key)!r}, the run is {run.summary[key]!r}")
    out: list[Violation] = []
    n, wins = run.summary["episodes"], run.summary["successes"]
    _, hi = wilson_interval(wins, n)
    if baseline["success_rate"] > hi:
        out.append(Violation("success_rate", baseline["success_rate"], wins / n, hi))
    for key, abs_tol in GATED_ERRORS.items():
        base = baseline["median_target_errors"].get(key)
        if base is None or not math.isfinite(base):
            continue
        values = [run.target_error(r, key) for r in run.records]
        lo, _ = bootstrap_median_ci(values)
        bound = base * (1 + rel_tol) + abs_tol
        if lo > bound:
            out.append(Violation(f"median {key}", base, float(np.median(values)), bound))
    return out
