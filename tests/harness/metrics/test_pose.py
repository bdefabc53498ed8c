"""Pose errors against independent references: scipy's rotations, a numerical minimum over the
points of two lines, hand-computed cases at the thresholds."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from harness.contract import ArticulationEstimate, Joint, Part
from harness.contract.geometry import make_pose
from harness.metrics import (
    ArticulationErrors,
    JointErrors,
    PartErrors,
    articulation_errors,
    axis_angle_error_deg,
    axis_distance_m,
    rotation_error_deg,
    translation_error_m,
)

pytestmark = pytest.mark.unit


# --- rotation and translation ------------------------------------------------------------------


def test_rotation_error_is_the_magnitude_of_the_relative_rotation() -> None:
    a = Rotation.random(50, random_state=0)
    b = Rotation.random(50, random_state=1)
    for ra, rb in zip(a, b, strict=True):
        expected = np.degrees((ra * rb.inv()).magnitude())
        assert rotation_error_deg(ra.as_matrix(), rb.as_matrix()) == pytest.approx(expected, abs=1e-6)
        # symmetric in its arguments
        assert rotation_error_deg(rb.as_matrix(), ra.as_matrix()) == pytest.approx(expected, abs=1e-6)
    r = Rotation.random(random_state=2).as_matrix()
    assert rotation_error_deg(r, r) == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize("deg", [0.5, 5.0, 30.0, 90.0, 179.0, 180.0])
def test_rotation_error_of_a_known_angle(deg: float) -> None:
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    base = Rotation.from_euler("xyz", [0.3, -0.2, 1.1])
    est = Rotation.from_rotvec(np.radians(deg) * axis) * base
    assert rotation_error_deg(est.as_matrix(), base.as_matrix()) == pytest.approx(deg, abs=1e-5)


def test_rotation_error_survives_round_off_beyond_the_arccos_domain() -> None:
    """A trace a hair above 3 (identical rotations) or below -1 (a half turn) is clipped, not NaN."""
    r = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    assert rotation_error_deg(r * (1 + 1e-12), r) == pytest.approx(0.0, abs=1e-3)
    half_turn = np.diag([-1.0, -1.0, 1.0]) * (1 + 1e-12)  # trace - 1 = -2 (1 + 1e-12) < -2
    assert (np.trace(half_turn) - 1) / 2 < -1.0
    assert rotation_error_deg(half_turn, np.eye(3)) == pytest.approx(180.0, abs=1e-3)


def test_translation_error_is_euclidean() -> None:
    assert translation_error_m([1, 2, 3], [1, 2, 5]) == pytest.approx(2.0)
    assert translation_error_m([0.0, 0.0, 0.0], [0.03, -0.04, 0.0]) == pytest.approx(0.05)
    rng = np.random.default_rng(3)
    for _ in range(10):
        a, b = rng.normal(size=3), rng.normal(size=3)
        assert translation_error_m(a, b) == pytest.approx(math.dist(a, b), rel=1e-12)


def test_metrics_compute_in_double_precision_whatever_the_input_dtype() -> None:
    """Float32 inputs (the observation's points are float32) are measured in float64: the
    result equals the metric of the same values cast to float64."""
    r1 = Rotation.from_euler("xyz", [0.31, -0.27, 1.13]).as_matrix().astype(np.float32)
    r2 = Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_matrix().astype(np.float32)
    p1 = np.array([0.123456, 0.654321, 1.1111], np.float32)
    p2 = np.array([0.7, -0.3333, 0.42], np.float32)
    u1 = np.array([0.3, 0.4, 0.866], np.float32)
    u2 = np.array([0.1, 0.9, -0.2], np.float32)
    f = np.float64
    assert rotation_error_deg(r1, r2) == pytest.approx(rotation_error_deg(r1.astype(f), r2.astype(f)), rel=1e-12)
    assert translation_error_m(p1, p2) == pytest.approx(translation_error_m(p1.astype(f), p2.astype(f)), rel=1e-13)
    assert axis_angle_error_deg(u1, u2) == pytest.approx(axis_angle_error_deg(u1.astype(f), u2.astype(f)), rel=1e-12)
    assert axis_distance_m(p1, u1, p2, u2) == pytest.approx(
        axis_distance_m(p1.astype(f), u1.astype(f), p2.astype(f), u2.astype(f)), rel=1e-12
    )


# --- axes ----------------------------------------------------------------------------------------


def test_axis_angle_is_sign_invariant() -> None:
    u = np.array([0.0, 0.0, 1.0])
    v = Rotation.from_euler("x", 10, degrees=True).apply(u)
    assert axis_angle_error_deg(v, u) == pytest.approx(10.0)
    assert axis_angle_error_deg(-v, u) == pytest.approx(10.0)
    assert axis_angle_error_deg(v, -u) == pytest.approx(10.0)
    assert axis_angle_error_deg(-v, -u) == pytest.approx(10.0)
    # 170 degrees apart is the same line as 10 degrees apart
    w = Rotation.from_euler("x", 170, degrees=True).apply(u)
    assert axis_angle_error_deg(w, u) == pytest.approx(10.0)
    assert axis_angle_error_deg([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]) == pytest.approx(90.0)
    assert axis_angle_error_deg(u, -u) == pytest.approx(0.0, abs=1e-6)


def test_axis_angle_against_scipy_and_for_unnormalised_axes() -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        # the angle between the two lines, from scipy's alignment of the unit vectors
        rot, _ = Rotation.align_vectors([a / np.linalg.norm(a)], [b / np.linalg.norm(b)])
        ang = np.degrees(rot.magnitude())
        expected = min(ang, 180.0 - ang)
        assert axis_angle_error_deg(a, b) == pytest.approx(expected, abs=1e-6)
        assert axis_angle_error_deg(2.5 * a, 0.1 * b) == pytest.approx(expected, abs=1e-6)


def test_axis_angle_of_identical_or_opposite_axes_is_zero_despite_round_off() -> None:
    """These vectors give a raw cosine of 1 + 2e-16 and -1 - 2e-16: clipped, not a domain error."""
    a = np.array([2.0427716074923303, 0.6467029962018469, 0.6630633723762617])
    b = np.array([-0.5140063716874629, -1.6480751708556527, 0.16746474422274113])
    assert a @ a / (np.linalg.norm(a) * np.linalg.norm(a)) > 1.0
    assert b @ -b / (np.linalg.norm(b) * np.linalg.norm(b)) < -1.0
    assert axis_angle_error_deg(a, a) == pytest.approx(0.0, abs=1e-6)
    assert axis_angle_error_deg(b, -b) == pytest.approx(0.0, abs=1e-6)


def _brute_force_line_distance(p1: np.ndarray, u1: np.ndarray, p2: np.ndarray, u2: np.ndarray) -> float:
    """min over s, t of |p1 + s u1 - p2 - t u2|: a grid search refined by a local minimiser."""

    def dist(st: np.ndarray) -> float:
        return float(np.linalg.norm(p1 + st[0] * u1 - p2 - st[1] * u2))

    grid = np.linspace(-10.0, 10.0, 81)
    best = min(((s, t) for s in grid for t in grid), key=lambda st: dist(np.array(st)))
    res = minimize(
        lambda st: dist(st) ** 2,
        x0=np.array(best),
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 5000},
    )
    return math.sqrt(max(res.fun, 0.0))


def test_axis_distance_is_the_minimum_over_points_of_both_lines() -> None:
    rng = np.random.default_rng(0)
    for _ in range(8):
        p1, p2 = rng.normal(size=3), rng.normal(size=3)
        u1, u2 = rng.normal(size=3), rng.normal(size=3)
        u1, u2 = u1 / np.linalg.norm(u1), u2 / np.linalg.norm(u2)
        assert axis_distance_m(p1, u1, p2, u2) == pytest.approx(_brute_force_line_distance(p1, u1, p2, u2), abs=1e-5)
        # the direction's length and sign do not matter
        assert axis_distance_m(p1, -3 * u1, p2, 0.5 * u2) == pytest.approx(axis_distance_m(p1, u1, p2, u2), abs=1e-9)


def test_axis_distance_of_parallel_lines() -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        p1, p2 = rng.normal(size=3), rng.normal(size=3)
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        d = p1 - p2
        by_hand = np.linalg.norm(d - (d @ u) * u)  # perpendicular part of the offset
        assert axis_distance_m(p1, u, p2, u) == pytest.approx(by_hand, abs=1e-9)
        assert axis_distance_m(p1, -u, p2, 2 * u) == pytest.approx(by_hand, abs=1e-9)
        assert axis_distance_m(p1, u, p2, u) == pytest.approx(_brute_force_line_distance(p1, u, p2, u), abs=1e-5)
    # offset along the axis does not count, only across it
    assert axis_distance_m([0, 1, 0], [1, 0, 0], [5, 0, 0], [-1, 0, 0]) == pytest.approx(1.0)
    assert axis_distance_m([3.0, 0.0, 0.0], [1, 0, 0], [0.0, 0.0, 0.0], [1, 0, 0]) == pytest.approx(0.0)
    # non-unit directions of parallel lines
    assert axis_distance_m([0.0, 0.0, 2.0], [0, 4, 0], [7.0, 3.0, 0.0], [0, -2, 0]) == pytest.approx(
        math.hypot(7.0, 2.0)
    )


def test_axis_distance_near_parallel_threshold() -> None:
    """Below ``eps`` (1e-6) of sine the axes count as parallel: the distance from p_est to the
    ground-truth line. Above it, coplanar lines intersect (distance 0)."""
    p_est, p_gt = np.array([0.0, 1.0, 0.0]), np.zeros(3)
    u_gt = np.array([1.0, 0.0, 0.0])
    for delta, expected in ((1e-7, 1.0), (5e-7, 1.0), (1e-5, 0.0), (0.1, 0.0)):
        u_est = np.array([math.cos(delta), math.sin(delta), 0.0])  # in the plane of both points
        assert axis_distance_m(p_est, u_est, p_gt, u_gt) == pytest.approx(expected, abs=1e-9), delta
    # the threshold is on the sine of the angle, whatever the directions' lengths
    for scale in (1e-3, 1e3):
        u_est = scale * np.array([math.cos(1e-5), math.sin(1e-5), 0.0])
        assert axis_distance_m(p_est, u_est, p_gt, 7.0 * u_gt) == pytest.approx(0.0, abs=1e-9), scale
        u_est = scale * np.array([math.cos(1e-7), math.sin(1e-7), 0.0])
        assert axis_distance_m(p_est, u_est, p_gt, 7.0 * u_gt) == pytest.approx(1.0, abs=1e-9), scale
    # a custom eps moves the threshold
    u_est = np.array([math.cos(1e-5), math.sin(1e-5), 0.0])
    assert axis_distance_m(p_est, u_est, p_gt, u_gt, eps=1e-4) == pytest.approx(1.0, abs=1e-9)


# --- part and joint errors -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "rot, trans, ok",
    [
        (0.0, 0.0, True),
        (5.0, 0.05, True),  # inclusive at both thresholds
        (4.99, 0.0499, True),
        (5.0001, 0.0, False),  # rotation alone fails
        (5.0001, 0.05, False),
        (0.0, 0.0501, False),  # translation alone fails
        (5.0, 0.0501, False),
        (10.0, 0.2, False),
        (math.inf, 0.0, False),
    ],
)
def test_within_5deg_5cm_needs_both_thresholds(rot: float, trans: float, ok: bool) -> None:
    assert PartErrors(rot, trans).within_5deg_5cm is ok


def _laptop(lid_angle: float, lid_pose: np.ndarray, axis: list[float], pivot: list[float]) -> ArticulationEstimate:
    return ArticulationEstimate(
        "laptop",
        (Part("base", np.eye(4), [0.1, 0.15, 0.01]), Part("lid", lid_pose, [0.1, 0.15, 0.004])),
        (Joint("base", "lid", "revolute", axis, pivot, lid_angle, [0.0, 2.6]),),
    )


def test_articulation_errors_per_part_and_joint() -> None:
    gt_r = Rotation.from_euler("xyz", [0.2, 0.1, -0.4])
    gt = _laptop(1.2, make_pose(gt_r.as_matrix(), [0.1, 0.2, 0.3]), [0.0, 1.0, 0.0], [0.0, 0.0, 0.0])
    est_r = Rotation.from_euler("z", 7, degrees=True) * gt_r
    axis = Rotation.from_euler("x", 3, degrees=True).apply([0.0, 1.0, 0.0])
    est = _laptop(0.9, make_pose(est_r.as_matrix(), [0.1, 0.23, 0.34]), axis.tolist(), [0.02, 0.0, 0.0])
    e = articulation_errors(est, gt)
    assert set(e.parts) == {"base", "lid"} and set(e.joints) == {"lid"}
    assert e.parts["base"].rotation_error_deg == pytest.approx(0.0, abs=1e-5)
    assert e.parts["base"].translation_error_m == pytest.approx(0.0)
    assert e.parts["lid"].rotation_error_deg == pytest.approx(7.0, abs=1e-6)
    assert e.parts["lid"].translation_error_m == pytest.approx(0.05)
    assert not e.parts["lid"].within_5deg_5cm and e.parts["base"].within_5deg_5cm
    j = e.joints["lid"]
    assert j.axis_angle_error_deg == pytest.approx(3.0, abs=1e-6)
    # the y axis through the origin against a line through (0.02, 0, 0) tilted about x: 0.02 apart
    assert j.axis_distance_error_m == pytest.approx(0.02, abs=1e-9)
    # the estimate is *below* the truth: the error is still positive
    assert j.state_error == pytest.approx(0.3)
    assert articulation_errors(gt, est).joints["lid"].state_error == pytest.approx(0.3)


def test_the_front_error_is_the_distance_of_the_front_faces_centres() -> None:
    """A drawer 0.4 deep (half 0.2) whose estimate is turned 90 degrees about its centre: the
    box centres agree, the fronts lie 0.2 sqrt 2 apart; a box estimated 5 cm too deep at the
    same front has a 5 cm centre error and no front error."""
    from harness.metrics.pose import front_centre

    ext = np.array([0.2, 0.3, 0.1])
    gt_pose = make_pose(Rotation.from_euler("z", 30, degrees=True).as_matrix(), [0.5, -0.1, 0.4])
    np.testing.assert_allclose(front_centre(gt_pose, ext), gt_pose[:3, 3] + 0.2 * gt_pose[:3, 0])
    turned = gt_pose @ make_pose(Rotation.from_euler("z", 90, degrees=True).as_matrix(), [0.0, 0.0, 0.0])
    deeper = gt_pose @ make_pose(None, [-0.05, 0.0, 0.0])

    def errors(pose: np.ndarray, extents: np.ndarray) -> PartErrors:
        est = ArticulationEstimate("drawer", (Part("body", pose, extents),), ())
        return articulation_errors(est, ArticulationEstimate("drawer", (Part("body", gt_pose, ext),), ())).parts["body"]

    e = errors(turned, ext)
    assert e.translation_error_m == pytest.approx(0.0, abs=1e-12)
    assert e.front_error_m == pytest.approx(0.2 * math.sqrt(2))
    e = errors(deeper, ext + np.array([0.05, 0.0, 0.0]))
    assert e.translation_error_m == pytest.approx(0.05) and e.front_error_m == pytest.approx(0.0, abs=1e-12)


def test_prismatic_joints_have_no_axis_distance_and_missing_parts_are_absent() -> None:
    gt = ArticulationEstimate(
        "drawer",
        (
            Part("body", np.eye(4), [0.2, 0.2, 0.3]),
            Part("drawer_0", make_pose(None, [0.1, 0, 0.2]), [0.2, 0.2, 0.05]),
            Part("drawer_1", make_pose(None, [0.1, 0, 0.1]), [0.2, 0.2, 0.05]),
        ),
        (
            Joint("body", "drawer_0", "prismatic", [1, 0, 0], [0.1, 0, 0.2], 0.10, [0, 0.3]),
            Joint("body", "drawer_1", "prismatic", [1, 0, 0], [0.1, 0, 0.1], 0.0, [0, 0.3]),
        ),
    )
    # the estimate lists its parts in another order and lacks drawer_1 and its joint
    est = ArticulationEstimate(
        "drawer",
        (
            Part("body", np.eye(4), [0.2, 0.2, 0.3]),
            Part("drawer_0", make_pose(None, [0.1, 0.03, 0.2]), [0.2, 0.2, 0.05]),
        ),
        (Joint("body", "drawer_0", "prismatic", [0, 1, 0], [5.0, 5.0, 5.0], 0.04, [0, 0.3]),),
    )
    e = articulation_errors(est, gt)
    assert set(e.parts) == {"body", "drawer_0"} and set(e.joints) == {"drawer_0"}
    assert e.parts["drawer_0"].translation_error_m == pytest.approx(0.03)
    assert e.joints["drawer_0"].axis_distance_error_m is None
    assert e.joints["drawer_0"].axis_angle_error_deg == pytest.approx(90.0)
    assert e.joints["drawer_0"].state_error == pytest.approx(0.06)  # 0.04 estimated, 0.10 true


def test_a_missing_part_or_joint_does_not_hide_the_ones_after_it() -> None:
    gt = ArticulationEstimate(
        "drawer",
        tuple(
            Part(n, make_pose(None, [0, 0, 0.1 * i]), [0.2, 0.2, 0.05])
            for i, n in enumerate(("body", "d0", "d1", "d2"))
        ),
        tuple(Joint("body", n, "prismatic", [1, 0, 0], [0, 0, 0], 0.1, [0, 0.3]) for n in ("d0", "d1", "d2")),
    )
    # the estimate lacks the part d1 (and so its joint) and the joint of d0 (the first joint)
    est = ArticulationEstimate(
        "drawer",
        tuple(
            Part(n, make_pose(None, [0, 0.01, 0.1 * i]), [0.2, 0.2, 0.05])
            for i, n in enumerate(("body", "d0", "d1", "d2"))
            if n != "d1"
        ),
        (Joint("body", "d2", "prismatic", [1, 0, 0], [0, 0, 0], 0.15, [0, 0.3]),),
    )
    e = articulation_errors(est, gt)
    assert set(e.parts) == {"body", "d0", "d2"} and set(e.joints) == {"d2"}
    assert all(p.translation_error_m == pytest.approx(0.01) for p in e.parts.values())
    assert e.joints["d2"].state_error == pytest.approx(0.05)


def test_articulation_errors_round_trip_through_json() -> None:
    e = ArticulationErrors(
        {"body": PartErrors(1.5, 0.01), "lid": PartErrors(6.0, 0.002)},
        {"lid": JointErrors(2.0, 0.015, 0.3), "drawer_0": JointErrors(1.0, None, 0.02)},
    )
    d = json.loads(json.dumps(e.to_dict()))
    assert d["parts"]["body"] == {
        "rotation_error_deg": 1.5,
        "translation_error_m": 0.01,
        "front_error_m": None,
        "within_5deg_5cm": True,
    }
    assert d["parts"]["lid"]["within_5deg_5cm"] is False
    assert d["joints"]["drawer_0"] == {"axis_angle_error_deg": 1.0, "axis_distance_error_m": None, "state_error": 0.02}
    assert ArticulationErrors.from_dict(d) == e
    # within_5deg_5cm is recomputed from the errors, never trusted from the file
    d["parts"]["lid"]["within_5deg_5cm"] = True
    assert not ArticulationErrors.from_dict(d).parts["lid"].within_5deg_5cm
    back = ArticulationErrors.from_dict(
        {
            "parts": {"a": {"rotation_error_deg": 1, "translation_error_m": 0}},
            "joints": {"a": {"axis_angle_error_deg": 1, "axis_distance_error_m": 2, "state_error": 0}},
        }
    )
    assert isinstance(back.parts["a"].rotation_error_deg, float) and isinstance(
        back.joints["a"].axis_distance_error_m, float
    )
    assert isinstance(back.joints["a"].state_error, float) and isinstance(back.joints["a"].axis_angle_error_deg, float)


def test_the_front_centre_is_computed_in_double_precision_whatever_the_pose_dtype() -> None:
    """A float32 pose (a network's output) gives the front centre of the same values cast to
    float64, not one rounded to float32."""
    from harness.metrics.pose import front_centre

    pose = make_pose(Rotation.from_euler("xyz", [0.31, -0.27, 1.13]).as_matrix(), [0.123456, -0.654321, 1.1111])
    p32, ext = pose.astype(np.float32), np.array([0.2123, 0.3, 0.1], np.float32)
    got = front_centre(p32, ext)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, p32[:3, 3].astype(np.float64) + p32[:3, 0].astype(np.float64) * float(ext[0]))


def test_the_front_error_survives_the_json_round_trip() -> None:
    """A record read back keeps each part's front error (and its absence in an older record)."""
    e = ArticulationErrors({"drawer_0": PartErrors(1.5, 0.04, 0.0125), "body": PartErrors(0.5, 0.01, 0.0)}, {})
    back = ArticulationErrors.from_dict(json.loads(json.dumps(e.to_dict())))
    assert back == e
    assert back.parts["drawer_0"].front_error_m == 0.0125 and back.parts["body"].front_error_m == 0.0
    older = {"parts": {"lid": {"rotation_error_deg": 1.0, "translation_error_m": 0.1}}, "joints": {}}
    assert ArticulationErrors.from_dict(older).parts["lid"].front_error_m is None
    as_int = {"parts": {"lid": {"rotation_error_deg": 1, "translation_error_m": 0, "front_error_m": 1}}, "joints": {}}
    assert isinstance(ArticulationErrors.from_dict(as_int).parts["lid"].front_error_m, float)
