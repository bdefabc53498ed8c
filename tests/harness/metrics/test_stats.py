"""Statistics against closed forms and brute force: the Wilson formula, a bootstrap written out
draw by draw with the same generator, binomial sums for McNemar, ranks for Spearman."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from scipy import stats as sps

from harness.metrics import bootstrap_median_ci, mcnemar_exact, spearman, summarize, wilson_interval
from harness.metrics.stats import percentile

pytestmark = pytest.mark.unit

Z95 = 1.959963984540054


def _wilson_by_formula(k: int, n: int, z: float) -> tuple[float, float]:
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


# --- Wilson ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("z", [Z95, 1.0, 2.5758293035489])
def test_wilson_matches_the_closed_form(z: float) -> None:
    for n in range(1, 41):
        for k in range(1, n):  # the ends are exact, tested below
            lo, hi = wilson_interval(k, n, z=z)
            flo, fhi = _wilson_by_formula(k, n, z)
            assert lo == pytest.approx(flo, abs=1e-12) and hi == pytest.approx(fhi, abs=1e-12), (k, n)


def test_wilson_default_is_95_percent() -> None:
    assert wilson_interval(8, 10) == pytest.approx(_wilson_by_formula(8, 10, Z95), abs=1e-12)
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)


def test_wilson_is_exact_at_the_boundaries() -> None:
    for n in (1, 2, 6, 10, 100, 1000):
        lo0, hi0 = wilson_interval(0, n)
        assert lo0 == 0.0 and hi0 == pytest.approx(_wilson_by_formula(0, n, Z95)[1], abs=1e-12)
        lon, hin = wilson_interval(n, n)
        assert hin == 1.0 and lon == pytest.approx(_wilson_by_formula(n, n, Z95)[0], abs=1e-12)
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0 and lo == pytest.approx(0.9630, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_wilson_is_monotone_in_k_and_contains_the_rate() -> None:
    for n in (1, 2, 3, 7, 20, 57):
        ends = [wilson_interval(k, n) for k in range(n + 1)]
        for k, (lo, hi) in enumerate(ends):
            assert 0.0 <= lo <= k / n <= hi <= 1.0
            assert lo < hi
        for (lo_a, hi_a), (lo_b, hi_b) in itertools.pairwise(ends):
            assert lo_a < lo_b and hi_a < hi_b


def test_wilson_rejects_impossible_counts() -> None:
    for k, n in ((-1, 5), (6, 5), (1, 0)):
        with pytest.raises(ValueError, match="successes must lie"):
            wilson_interval(k, n)


# --- summarize ------------------------------------------------------------------------------------


def test_failed_estimates_are_never_dropped() -> None:
    s = summarize([1.0, 2.0, None, None, None])
    assert s == {"mean": 1.5, "median": math.inf, "n": 2, "failed": 3}
    # a failure ranks above every value: the median of [1, 2, 3, inf] is (2 + 3) / 2
    assert summarize([3.0, None, 1.0, 2.0]) == {"mean": 2.0, "median": 2.5, "n": 3, "failed": 1}
    assert summarize([5.0, None, 1.0]) == {"mean": 3.0, "median": 5.0, "n": 2, "failed": 1}
    assert summarize([0.0, 0.0, None, None]) == {"mean": 0.0, "median": math.inf, "n": 2, "failed": 2}


def test_summarize_edge_cases() -> None:
    assert summarize([]) == {"mean": None, "median": None, "n": 0, "failed": 0}
    assert summarize([None, None]) == {"mean": None, "median": math.inf, "n": 0, "failed": 2}
    one = summarize([0.25])
    assert one == {"mean": 0.25, "median": 0.25, "n": 1, "failed": 0}
    assert isinstance(one["mean"], float) and isinstance(one["median"], float)
    ints = summarize([1, 2])
    assert ints == {"mean": 1.5, "median": 1.5, "n": 2, "failed": 0}


# --- bootstrap --------------------------------------------------------------------------------


def _percentile_by_hand(sorted_values: list[float], q: float) -> float:
    """Linear interpolation between order statistics (numpy's default percentile method)."""
    pos = q / 100 * (len(sorted_values) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    a, b, t = sorted_values[lo], sorted_values[hi], pos - lo
    if a == b or t == 0:  # also the rule where both are +inf (a failed estimate ranks as +inf)
        return a
    return a + (b - a) * t


def _brute_force_bootstrap(values: list[float], seed: int, n_boot: int) -> tuple[float, float]:
    """Resample ``len(values)`` draws with replacement, one draw at a time, from the same generator."""
    rng = np.random.default_rng(seed)
    n = len(values)
    meds = []
    for _ in range(n_boot):
        sample = sorted(values[int(rng.integers(0, n))] for _ in range(n))
        mid = n // 2
        meds.append(sample[mid] if n % 2 else (sample[mid - 1] + sample[mid]) / 2)
    meds.sort()
    return _percentile_by_hand(meds, 2.5), _percentile_by_hand(meds, 97.5)


@pytest.mark.parametrize("seed", [0, 3])
def test_bootstrap_matches_a_brute_force_bootstrap(seed: int) -> None:
    values = list(np.random.default_rng(10 + seed).exponential(size=9))
    for n_boot in (50, 401):
        got = bootstrap_median_ci(values, rng_seed=seed, n_boot=n_boot)
        assert got == pytest.approx(_brute_force_bootstrap(values, seed, n_boot), abs=1e-12)
    even = [0.1, 0.4, 0.2, 0.9, 0.3, 0.8]
    assert bootstrap_median_ci(even, rng_seed=seed, n_boot=300) == pytest.approx(
        _brute_force_bootstrap(even, seed, 300), abs=1e-12
    )


def test_bootstrap_defaults_are_seed_0_and_2000_resamples() -> None:
    values = list(np.random.default_rng(3).exponential(size=40))
    got = bootstrap_median_ci(values)
    assert got == pytest.approx(_brute_force_bootstrap(values, 0, 2000), abs=1e-12)
    # these data tell the defaults apart: another seed or one resample more moves an end
    assert got != pytest.approx(_brute_force_bootstrap(values, 1, 2000), abs=1e-12)
    assert got != pytest.approx(_brute_force_bootstrap(values, 0, 2001), abs=1e-12)


def test_bootstrap_can_draw_every_element() -> None:
    """With one large value in three, about a quarter of the resample medians are large, so the
    upper end is the large value: wherever it sits, first or last."""
    assert bootstrap_median_ci([0.0, 0.0, 10.0], n_boot=500) == (0.0, 10.0)
    assert bootstrap_median_ci([10.0, 0.0, 0.0], n_boot=500) == (0.0, 10.0)
    assert bootstrap_median_ci([-10.0, 0.0, 0.0], n_boot=500) == (-10.0, 0.0)
    assert bootstrap_median_ci([0.0, 0.0, -10.0], n_boot=500) == (-10.0, 0.0)


def test_bootstrap_percentiles_are_2_5_and_97_5() -> None:
    """On 40 continuous values the resample medians hardly tie, so the 2.5 and 97.5 percentiles
    differ from their neighbours; both ends equal the brute-force percentiles."""
    values = np.random.default_rng(8).normal(size=40)
    lo, hi = bootstrap_median_ci(values, n_boot=1000)
    assert (lo, hi) == pytest.approx(_brute_force_bootstrap(list(values), 0, 1000), abs=1e-12)
    meds = np.sort(np.median(values[np.random.default_rng(0).integers(0, 40, size=(1000, 40))], axis=1))
    assert (lo, hi) == pytest.approx(
        (_percentile_by_hand(list(meds), 2.5), _percentile_by_hand(list(meds), 97.5)), abs=1e-12
    )
    for q_lo, q_hi in ((1.5, 96.5), (3.5, 98.5), (5.0, 95.0), (0.0, 100.0)):
        assert lo != pytest.approx(_percentile_by_hand(list(meds), q_lo), abs=1e-9)
        assert hi != pytest.approx(_percentile_by_hand(list(meds), q_hi), abs=1e-9)
    assert values.min() < lo < np.median(values) < hi < values.max()


def test_bootstrap_with_no_or_one_value() -> None:
    lo, hi = bootstrap_median_ci([])
    assert math.isnan(lo) and math.isnan(hi)
    assert bootstrap_median_ci([0.3]) == (0.3, 0.3)
    assert isinstance(bootstrap_median_ci([1, 2, 3])[0], float)


# --- McNemar --------------------------------------------------------------------------------------


def _exact_two_sided(n10: int, n01: int) -> float:
    n = n10 + n01
    k = min(n10, n01)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def test_mcnemar_counts_discordant_pairs_the_right_way_round() -> None:
    a = [True, True, True, False, False, True, False, True]
    b = [True, False, False, True, False, False, False, True]
    # a succeeded alone on episodes 1, 2, 5; b alone on episode 3
    out = mcnemar_exact(a, b)
    assert out["a_only"] == 3 and out["b_only"] == 1
    assert out["p_value"] == pytest.approx(_exact_two_sided(3, 1), abs=1e-12)
    swapped = mcnemar_exact(b, a)
    assert swapped["a_only"] == 1 and swapped["b_only"] == 3
    assert swapped["p_value"] == pytest.approx(out["p_value"])


@pytest.mark.parametrize("n10, n01", [(0, 5), (5, 0), (1, 9), (7, 3), (4, 4), (0, 1), (12, 2)])
def test_mcnemar_p_value_is_the_exact_binomial(n10: int, n01: int) -> None:
    concordant = 3
    a = [True] * n10 + [False] * n01 + [True] * concordant + [False] * concordant
    b = [False] * n10 + [True] * n01 + [True] * concordant + [False] * concordant
    out = mcnemar_exact(a, b)
    assert (out["a_only"], out["b_only"]) == (n10, n01)
    assert out["p_value"] == pytest.approx(_exact_two_sided(n10, n01), abs=1e-12)
    assert 0.0 < out["p_value"] <= 1.0


def test_mcnemar_without_discordant_pairs_and_bad_lengths() -> None:
    assert mcnemar_exact([True, False, True], [True, False, True]) == {"a_only": 0, "b_only": 0, "p_value": 1.0}
    assert mcnemar_exact([], []) == {"a_only": 0, "b_only": 0, "p_value": 1.0}
    with pytest.raises(ValueError, match="differ in length"):
        mcnemar_exact([True], [True, False])


# --- Spearman ----------------------------------------------------------------------------------


def _spearman_by_ranks(x: list[float], y: list[float]) -> float:
    rx, ry = sps.rankdata(x), sps.rankdata(y)  # average ranks for ties
    rx, ry = rx - rx.mean(), ry - ry.mean()
    return float((rx @ ry) / math.sqrt((rx @ rx) * (ry @ ry)))


def test_spearman_is_the_correlation_of_ranks() -> None:
    assert spearman([1.0, 2.0, 3.0], [10.0, 20.0, 30.0]) == pytest.approx(1.0)
    assert spearman([1.0, 2.0, 3.0], [3.0, 2.0, 1.0]) == pytest.approx(-1.0)
    assert spearman([1.0, 2.0, 3.0, 4.0], [1.0, 3.0, 2.0, 4.0]) == pytest.approx(0.8)
    rng = np.random.default_rng(5)
    x, y = list(rng.normal(size=12)), list(rng.normal(size=12))
    y[3] = y[4]  # a tie
    assert spearman(x, y) == pytest.approx(_spearman_by_ranks(x, y), abs=1e-12)
    # monotone transforms do not change it
    assert spearman(x, [math.exp(v) for v in y]) == pytest.approx(spearman(x, y), abs=1e-12)


def test_spearman_is_none_when_undefined() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # undefined is None, not scipy's constant-input warning
        assert spearman([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]) is None
        assert spearman([1.0, 2.0, 3.0], [4.0, 4.0, 4.0]) is None
    assert spearman([0.0, 0.5, 1.0], [1.0, 2.0, 3.0]) == pytest.approx(1.0)  # a range of exactly 1
    assert spearman([1.0, 2.0, 3.0], [0.0, 1.0, 0.5]) == pytest.approx(0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert spearman([1.0, math.nan, 3.0], [1.0, 2.0, 3.0]) is None
    assert spearman([1.0, 2.0], [2.0, 1.0]) is None
    assert spearman([], []) is None
    assert spearman([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]) is None
    assert spearman([1.0, 2.0, 3.0], [5.0, 5.0, 5.0]) is None
    assert spearman([1.0, 2.0, 3.0], [5.0, 5.0, 6.0]) == pytest.approx(_spearman_by_ranks([1, 2, 3], [5, 5, 6]))


def test_bootstrap_of_failed_estimates_is_infinite_not_nan() -> None:
    """A run whose estimates (mostly) failed has an infinite interval, not nan: numpy's percentile
    interpolates inf - inf = nan between two +inf neighbours (a bug found here and fixed)."""
    assert bootstrap_median_ci([math.inf] * 4) == (math.inf, math.inf)
    values = [0.1] + [math.inf] * 9
    assert bootstrap_median_ci(values, n_boot=300) == _brute_force_bootstrap(values, 0, 300)


def test_percentile_is_numpys_for_finite_values() -> None:
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 10, 101):
        v = rng.normal(size=n)
        for q in (0.0, 2.5, 25.0, 50.0, 97.5, 100.0, 33.3):
            assert percentile(v, q) == pytest.approx(float(np.percentile(v, q)), abs=1e-12), (n, q)
            assert percentile(list(v), q) == pytest.approx(_percentile_by_hand(sorted(v), q), abs=1e-12)
    assert percentile([3.0, 1.0, 2.0], 50.0) == 2.0  # sorts first
    assert percentile([1.0, 2.0], 50.0) == 1.5 and percentile([1.0, 2.0], 25.0) == 1.25
    assert isinstance(percentile([1, 2], 50.0), float)


def test_percentile_with_infinities() -> None:
    inf = math.inf
    assert percentile([inf, inf, inf], 50.0) == inf  # equal neighbours: their value
    assert percentile([1.0, inf, inf], 97.5) == inf
    assert percentile([1.0, 1.0, inf], 25.0) == 1.0
    assert percentile([1.0, inf], 50.0) == inf  # between a value and +inf: +inf
    assert percentile([1.0, 2.0, inf], 50.0) == 2.0  # exactly on an order statistic
    assert percentile([1.0, inf, inf], 0.0) == 1.0 and percentile([1.0, inf, inf], 100.0) == inf


def test_bootstrap_ci_defaults_are_the_summarys() -> None:
    """A curve's interval (:func:`bootstrap_ci` with its defaults) is drawn as the run summary's
    median interval is: seed 0, 2000 resamples; on data where another seed or one resample more
    moves an end."""
    from harness.metrics.stats import bootstrap_ci

    values = list(np.random.default_rng(3).exponential(size=40))
    assert bootstrap_ci(values, np.median) == bootstrap_median_ci(values, rng_seed=0, n_boot=2000)
    idx = np.random.default_rng(0).integers(0, 40, size=(2000, 40))
    means = np.sort(np.mean(np.asarray(values)[idx], axis=1))
    assert bootstrap_ci(values) == pytest.approx(
        (_percentile_by_hand(list(means), 2.5), _percentile_by_hand(list(means), 97.5)), abs=1e-12
    )


def test_bootstrap_computes_in_double_precision_whatever_the_input_dtype() -> None:
    """Float32 values are resampled and reduced in float64: the interval equals that of the same
    values cast to float64, for the mean and for the median."""
    from harness.metrics.stats import bootstrap_ci

    v32 = np.random.default_rng(4).normal(size=25).astype(np.float32)
    v64 = v32.astype(np.float64)
    assert bootstrap_ci(v32, n_boot=300) == bootstrap_ci(v64, n_boot=300)
    assert bootstrap_median_ci(v32[:24], n_boot=300) == bootstrap_median_ci(v64[:24], n_boot=300)
