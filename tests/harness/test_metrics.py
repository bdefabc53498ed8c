import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.metrics import (
    axis_angle_error_deg,
    axis_distance_m,
    rotation_error_deg,
    summarize,
    translation_error_m,
    wilson_interval,
)


def test_rotation_error_agrees_with_scipy() -> None:
    a = Rotation.random(50, random_state=0)
    b = Rotation.random(50, random_state=1)
    for ra, rb in zip(a, b, strict=True):
        expected = np.degrees((ra * rb.inv()).magnitude())
        assert rotation_error_deg(ra.as_matrix(), rb.as_matrix()) == pytest.approx(expected, abs=1e-6)
    r = Rotation.random(random_state=2).as_matrix()
    assert rotation_error_deg(r, r) == pytest.approx(0.0, abs=1e-5)


def test_axis_angle_is_sign_invariant() -> None:
    u = np.array([0.0, 0.0, 1.0])
    v = Rotation.from_euler("x", 10, degrees=True).apply(u)
    assert axis_angle_error_deg(v, u) == pytest.approx(10.0)
    assert axis_angle_error_deg(-v, u) == pytest.approx(10.0)
    assert translation_error_m([1, 2, 3], [1, 2, 5]) == pytest.approx(2.0)


def test_axis_distance_matches_numerical_minimisation() -> None:
    from scipy.optimize import minimize

    rng = np.random.default_rng(0)
    for _ in range(10):
        p1, p2 = rng.normal(size=3), rng.normal(size=3)
        u1, u2 = rng.normal(size=3), rng.normal(size=3)
        u1, u2 = u1 / np.linalg.norm(u1), u2 / np.linalg.norm(u2)

        def sq(st: np.ndarray, p1=p1, u1=u1, p2=p2, u2=u2) -> float:
            return float(np.sum((p1 + st[0] * u1 - p2 - st[1] * u2) ** 2))

        res = minimize(sq, x0=[0.0, 0.0], tol=1e-12)
        assert axis_distance_m(p1, u1, p2, u2) == pytest.approx(np.sqrt(res.fun), abs=1e-5)
    # parallel lines: point-to-line distance
    assert axis_distance_m([0, 1, 0], [1, 0, 0], [5, 0, 0], [-1, 0, 0]) == pytest.approx(1.0)


def test_wilson_interval_known_values() -> None:
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0 and lo == pytest.approx(0.9630, abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_failed_estimates_are_never_dropped() -> None:
    s = summarize([1.0, 2.0, None, None, None])
    assert s["failed"] == 3 and s["n"] == 2 and s["mean"] == 1.5 and s["median"] == float("inf")
