"""Success intervals, metric summaries, paired comparisons and rank statistics."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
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


def percentile(values: ArrayLike, q: float) -> float:
    """The ``q``-th percentile (0-100) by linear interpolation between order statistics, as
    numpy's default, except that equal neighbours (two +inf among them) give their value rather
    than the nan that ``inf - inf`` would."""
    v = np.sort(np.asarray(values, dtype=np.float64))
    pos = q / 100.0 * (len(v) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(v) - 1)
    a, b, t = float(v[lo]), float(v[hi]), pos - lo
    if a == b or t == 0:
        return a
    return a + (b - a) * t


def bootstrap_ci(
    values: ArrayLike, statistic: Callable[..., Any] = np.mean, rng_seed: int = 0, n_boot: int = 2000
) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of ``statistic`` (the mean by default; any numpy
    reduction that takes ``axis``) of ``values``; (nan, nan) when there are none."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return (math.nan, math.nan)
    rng = np.random.default_rng(rng_seed)
    stats_ = statistic(v[rng.integers(0, len(v), size=(n_boot, len(v)))], axis=1)
    return percentile(stats_, 2.5), percentile(stats_, 97.5)


def bootstrap_median_ci(values: Sequence[float], rng_seed: int = 0, n_boot: int = 2000) -> tuple[float, float]:
    """95 % percentile-bootstrap interval of the median of ``values``; +inf (a failed estimate)
    is allowed and ranks above every finite value."""
    return bootstrap_ci(values, np.median, rng_seed, n_boot)


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval (95 % by default) of ``successes`` out of ``n``; (0, 1) when n = 0.

    The ends are exact at the boundaries: the lower end is 0 when ``successes`` is 0 and the upper
    end is 1 when ``successes`` is ``n``.
    """
    if not 0 <= successes <= n:
        raise ValueError(f"successes must lie in [0, n], got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=float(2 * stats.norm.cdf(z) - 1), method="wilson")
    lo = 0.0 if successes == 0 else max(0.0, float(ci.low))
    hi = 1.0 if successes == n else min(1.0, float(ci.high))
    return lo, hi


def summarize(values: Sequence[float | None]) -> dict[str, float | int | None]:
    """Mean and median of a metric; ``None`` entries (failed estimates) count as +inf in the
    median and are reported in ``failed``; the mean is over the valid values only."""
    valid = [float(v) for v in values if v is not None]
    failed = len(values) - len(valid)
    ranked = valid + [math.inf] * failed
    return {
        "mean": float(np.mean(valid)) if valid else None,
        "median": float(np.median(ranked)) if ranked else None,
        "n": len(valid),
        "failed": failed,
    }
