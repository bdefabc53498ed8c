"""Paired comparisons and rank statistics for runs on the same seeds."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> dict[str, float | int]:
    """Exact (binomial) McNemar test on paired successes ``a`` and ``b`` (same episodes).

    Returns ``{"a_only": n10, "b_only": n01, "p_value": two-sided p}``; p = 1 with no
    discordant pairs.
    """
    if len(a) != len(b):
        raise ValueError(f"paired samples differ in length: {len(a)} vs {len(b)}")
    n10 = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    n01 = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    n = n10 + n01
    p = 1.0 if n == 0 else float(stats.binomtest(n10, n, 0.5, alternative="two-sided").pvalue)
    return {"a_only": n10, "b_only": n01, "p_value": min(1.0, p)}


def spearman(x: Sequence[float], y: Sequence[float]) -> float | None:
    """Spearman rank correlation, or None with fewer than 3 points or no variation."""
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    r = float(stats.spearmanr(x, y).statistic)
    return None if math.isnan(r) else r


def bootstrap_median_ci(values: Sequence[float], rng_seed: int = 0, n_boot: int = 2000) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the median of ``values`` (inf allowed)."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(rng_seed)
    meds = np.median(v[rng.integers(0, len(v), size=(n_boot, len(v)))], axis=1)
    return float(np.percentile(meds, 2.5)), float(np.percentile(meds, 97.5))
