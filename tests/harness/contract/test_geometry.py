"""Rigid-body helpers against scipy and hand-written matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.contract.geometry import (
    aligning_rotation,
    axis_angle_matrix,
    invert_pose,
    is_rotation,
    make_pose,
    matrix_to_quat_wxyz,
    pose_from_wxyz,
    quat_wxyz_to_matrix,
    rot_z,
    rpy_matrix,
    transform_points,
    wxyz_to_xyzw,
)

pytestmark = pytest.mark.unit


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_quaternion_conventions_match_scipy() -> None:
    rng = np.random.default_rng(0)
    for q in Rotation.random(20, random_state=1).as_quat():  # xyzw
        wxyz = np.r_[q[3], q[:3]]
        np.testing.assert_allclose(quat_wxyz_to_matrix(wxyz), Rotation.from_quat(q).as_matrix(), atol=1e-12)
        back = matrix_to_quat_wxyz(quat_wxyz_to_matrix(wxyz))
        assert min(np.abs(back - wxyz).max(), np.abs(back + wxyz).max()) < 1e-9
        np.testing.assert_allclose(np.abs(wxyz_to_xyzw(back)), np.abs(q), atol=1e-9)
        assert back[0] >= 0.0
    t = make_pose(Rotation.random(random_state=2).as_matrix(), rng.normal(size=3))
    np.testing.assert_allclose(t @ invert_pose(t), np.eye(4), atol=1e-12)


def test_quaternion_by_hand() -> None:
    # 90 degrees about z: w = cos 45, z = sin 45
    h = math.sqrt(0.5)
    np.testing.assert_allclose(quat_wxyz_to_matrix([h, 0, 0, h]), _rz(math.pi / 2), atol=1e-12)
    np.testing.assert_allclose(quat_wxyz_to_matrix([2.0, 0, 0, 0]), np.eye(3), atol=1e-12)  # normalised first
    np.testing.assert_allclose(matrix_to_quat_wxyz(_rz(math.pi / 2)), [h, 0, 0, h], atol=1e-12)
    np.testing.assert_array_equal(wxyz_to_xyzw([1.0, 2.0, 3.0, 4.0]), [2.0, 3.0, 4.0, 1.0])
    np.testing.assert_array_equal(
        wxyz_to_xyzw([[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]]), [[2, 3, 4, 1], [6, 7, 8, 5]]
    )


@pytest.mark.parametrize(
    "rotvec",
    [
        [math.pi, 0.0, 0.0],  # half turns: trace -1, each diagonal entry the largest in turn
        [0.0, math.pi, 0.0],
        [0.0, 0.0, math.pi],
        [2.5, 0.3, -0.2],  # large angles: the largest diagonal entry picks the branch
        [0.2, -2.6, 0.4],
        [-0.1, 0.3, 2.9],
        [0.0, 0.0, 0.0],
        [1e-9, 0.0, 0.0],
    ],
)
def test_matrix_to_quaternion_in_every_branch(rotvec: list[float]) -> None:
    r = Rotation.from_rotvec(rotvec)
    q = matrix_to_quat_wxyz(r.as_matrix())
    expected = np.r_[r.as_quat()[3], r.as_quat()[:3]]
    expected = expected if expected[0] > 0 or (expected[0] == 0 and q @ expected > 0) else -expected
    np.testing.assert_allclose(q, expected, atol=1e-9)
    assert q[0] >= 0.0 and np.linalg.norm(q) == pytest.approx(1.0)
    np.testing.assert_allclose(quat_wxyz_to_matrix(q), r.as_matrix(), atol=1e-12)


def test_rpy_is_fixed_axis_x_then_y_then_z() -> None:
    roll, pitch, yaw = 0.3, -0.5, 1.2
    np.testing.assert_allclose(rpy_matrix(roll, pitch, yaw), _rz(yaw) @ _ry(pitch) @ _rx(roll), atol=1e-12)


def test_axis_angle_and_rot_z_by_hand() -> None:
    np.testing.assert_allclose(rot_z(0.7), _rz(0.7), atol=1e-12)
    np.testing.assert_allclose(axis_angle_matrix([0, 0, 5.0], 0.7), _rz(0.7), atol=1e-12)  # axis normalised
    np.testing.assert_allclose(axis_angle_matrix([2.0, 0, 0], -0.4), _rx(-0.4), atol=1e-12)
    u = np.array([1.0, 2.0, 2.0]) / 3.0
    a = 1.1
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    rodrigues = np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k
    np.testing.assert_allclose(axis_angle_matrix(3 * u, a), rodrigues, atol=1e-12)


def test_poses_and_points() -> None:
    np.testing.assert_array_equal(make_pose(), np.eye(4))
    p = make_pose(_rz(0.5), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(p[:3, :3], _rz(0.5))
    np.testing.assert_array_equal(p[:3, 3], [1, 2, 3])
    np.testing.assert_array_equal(p[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(make_pose(translation=[1, 2, 3])[:3, :3], np.eye(3))
    h = math.sqrt(0.5)
    np.testing.assert_allclose(
        pose_from_wxyz([1, 2, 3], [h, 0, 0, h]), make_pose(_rz(math.pi / 2), [1, 2, 3]), atol=1e-12
    )
    pts = np.random.default_rng(0).normal(size=(6, 3))
    homog = np.c_[pts, np.ones(6)] @ p.T
    np.testing.assert_allclose(transform_points(p, pts), homog[:, :3], atol=1e-12)
    np.testing.assert_allclose(transform_points(invert_pose(p), transform_points(p, pts)), pts, atol=1e-12)
    np.testing.assert_allclose(invert_pose(p), np.linalg.inv(p), atol=1e-12)


def test_is_rotation() -> None:
    assert is_rotation(np.eye(3)) and is_rotation(_rz(2.0))
    assert not is_rotation(np.diag([1.0, 1.0, -1.0]))  # orthonormal, det -1
    assert not is_rotation(2 * np.eye(3))
    assert not is_rotation(np.eye(4))
    assert not is_rotation(np.full((3, 3), np.nan))
    assert is_rotation(_rz(0.2) * (1 + 1e-5)) and not is_rotation(_rz(0.2) * (1 + 1e-3))
    assert is_rotation(_rz(0.2) * (1 + 1e-3), tol=1e-2)


@pytest.mark.parametrize(
    ("a", "b"),
    [
        ([0, 0, 1], [0.1, -0.2, 0.97]),
        ([1, 0, 0], [0, 1, 0]),
        ([0, 0, 1], [0, 0, 1]),
        ([0, 0, 1], [0, 0, -3]),
        ([1, 0, 0], [-1, 0, 0]),
    ],
)
def test_aligning_rotation_is_the_smallest_turn(a: list[float], b: list[float]) -> None:
    r = aligning_rotation(a, b)
    ua, ub = np.asarray(a, float) / np.linalg.norm(a), np.asarray(b, float) / np.linalg.norm(b)
    assert is_rotation(r)
    np.testing.assert_allclose(r @ ua, ub, atol=1e-12)
    # its angle is the angle between the directions (no extra turn about either)
    angle = np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))
    assert angle == pytest.approx(np.arccos(np.clip(ua @ ub, -1, 1)), abs=1e-9)
