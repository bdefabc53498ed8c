"""Rigid-body helpers shared by every package (numpy and scipy only).

Poses are 4x4 homogeneous matrices, metres and radians. SAPIEN quaternions are ``wxyz``; scipy
and rerun use ``xyzw``. This module is the one place where quaternion conventions are
converted.

The quaternion and axis-angle conversions are written out rather than taken from scipy on
purpose: they feed the simulator (object and joint poses) and the policy's waypoints, and
scipy's arithmetic differs in the last bits, which moves every recorded episode by about 1e-7
(the suite checks that seeded episodes reproduce the committed reference records exactly).
The tests check them against scipy's :class:`~scipy.spatial.transform.Rotation`; URDF ``rpy``
angles, which only user assets use, are scipy's.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]


def wxyz_to_xyzw(q: ArrayLike) -> FloatArray:
    """Reorder a quaternion (..., 4) from SAPIEN's ``wxyz`` to scipy/rerun ``xyzw``."""
    a = np.asarray(q, dtype=np.float64)
    return np.concatenate([a[..., 1:], a[..., :1]], axis=-1)


def quat_wxyz_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrix (3, 3) of a unit quaternion given as ``(w, x, y, z)``."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_wxyz(r: ArrayLike) -> FloatArray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix (3, 3)."""
    m = np.asarray(r, dtype=np.float64)
    t = np.trace(m)
    if t > 0:
        s = 2.0 * np.sqrt(t + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    qa = np.asarray(q)
    qa /= np.linalg.norm(qa)
    return qa if qa[0] >= 0 else -qa


def rpy_matrix(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Rotation matrix (3, 3) of URDF ``rpy`` angles (rad): fixed-axis x, then y, then z."""
    return Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()


def make_pose(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> FloatArray:
    """4x4 pose from a rotation matrix (3, 3) and a translation (3,), metres."""
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = np.asarray(rotation, dtype=np.float64)
    if translation is not None:
        t[:3, 3] = np.asarray(translation, dtype=np.float64)
    return t


def pose_from_wxyz(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """4x4 pose from a SAPIEN-style position (3,) and ``wxyz`` quaternion (4,)."""
    return make_pose(quat_wxyz_to_matrix(q), p)


def invert_pose(t: ArrayLike) -> FloatArray:
    """Inverse of a rigid 4x4 pose."""
    m = np.asarray(t, dtype=np.float64)
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def axis_angle_matrix(axis: ArrayLike, angle: float) -> FloatArray:
    """Rotation matrix (3, 3) of ``angle`` radians about the unit ``axis`` (Rodrigues)."""
    u = np.asarray(axis, dtype=np.float64)
    u = u / np.linalg.norm(u)
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def rot_z(angle: float) -> FloatArray:
    """Rotation matrix (3, 3) of ``angle`` radians about +z."""
    return axis_angle_matrix([0.0, 0.0, 1.0], angle)


def transform_points(t: ArrayLike, points: ArrayLike) -> FloatArray:
    """Apply a 4x4 pose to points (N, 3)."""
    m = np.asarray(t, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return p @ m[:3, :3].T + m[:3, 3]


def backproject(depth: np.ndarray, intrinsics: np.ndarray, mask: np.ndarray) -> FloatArray:
    """Camera-frame points (M, 3) float64 of the masked pixels with depth > 0 (OpenCV pinhole:
    pixel (u, v) at depth z is ((u - cx) z / fx, (v - cy) z / fy, z)), in row-major order."""
    v, u = np.nonzero(mask & (depth > 0))
    z = depth[v, u].astype(np.float64)
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)


def is_rotation(r: ArrayLike, tol: float = 1e-4) -> bool:
    """True when ``r`` (3, 3) is orthonormal with determinant +1 within ``tol``."""
    m = np.asarray(r, dtype=np.float64)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        return False
    return bool(np.allclose(m @ m.T, np.eye(3), atol=tol) and abs(np.linalg.det(m) - 1.0) < tol)


def chordal_mean(rotations: np.ndarray) -> FloatArray:
    """Chordal L2 mean (3, 3) of rotations (N, 3, 3): the projection of their sum onto SO(3),
    the rotation nearest (Frobenius norm) to all of them together."""
    u, _, vt = np.linalg.svd(np.asarray(rotations, dtype=np.float64).sum(axis=0))
    d = np.sign(np.linalg.det(u @ vt))
    return np.asarray(u @ np.diag([1.0, 1.0, d]) @ vt)


def aligning_rotation(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """The smallest rotation (3, 3) that turns the direction ``a`` onto the direction ``b``
    (about their common normal; half a turn about a normal of ``a`` when they are opposite)."""
    u = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    v = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    n = np.cross(u, v)
    s, c = float(np.linalg.norm(n)), float(np.clip(u @ v, -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        n = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    return axis_angle_matrix(n, float(np.arctan2(s, c)))
