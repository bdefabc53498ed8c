"""Pose-error metrics and success statistics, as pure functions.

Units: errors in degrees and metres as named; inputs are 4x4 poses and 3-vectors in one frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from harness.contract import ArticulationEstimate


def rotation_error_deg(r_est: ArrayLike, r_gt: ArrayLike) -> float:
    """Geodesic angle between two rotations (3, 3): arccos(clip((tr(R_e R_g^T) - 1) / 2)), degrees."""
    m = np.asarray(r_est, dtype=np.float64) @ np.asarray(r_gt, dtype=np.float64).T
    return float(np.degrees(np.arccos(np.clip((np.trace(m) - 1.0) / 2.0, -1.0, 1.0))))


def translation_error_m(t_est: ArrayLike, t_gt: ArrayLike) -> float:
    """Distance between two points (3,), metres."""
    return float(np.linalg.norm(np.asarray(t_est, dtype=np.float64) - np.asarray(t_gt, dtype=np.float64)))


def axis_angle_error_deg(u_est: ArrayLike, u_gt: ArrayLike) -> float:
    """Sign-invariant angle between two axis directions (3,): min(a, 180 - a), degrees."""
    a, b = np.asarray(u_est, dtype=np.float64), np.asarray(u_gt, dtype=np.float64)
    cos = float(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))
    ang = math.degrees(math.acos(cos))
    return min(ang, 180.0 - ang)


def axis_distance_m(p_est: ArrayLike, u_est: ArrayLike, p_gt: ArrayLike, u_gt: ArrayLike, eps: float = 1e-6) -> float:
    """Distance between the lines p_est + s u_est and p_gt + t u_gt, metres.

    For (near-)parallel axes the distance from ``p_est`` to the ground-truth line is used.
    """
    p1, u1 = np.asarray(p_est, dtype=np.float64), np.asarray(u_est, dtype=np.float64)
    p2, u2 = np.asarray(p_gt, dtype=np.float64), np.asarray(u_gt, dtype=np.float64)
    u1, u2 = u1 / np.linalg.norm(u1), u2 / np.linalg.norm(u2)
    cross = np.cross(u1, u2)
    norm = float(np.linalg.norm(cross))
    d = p1 - p2
    if norm < eps:
        return float(np.linalg.norm(d - (d @ u2) * u2))
    return float(abs(d @ cross) / norm)


def articulation_errors(est: ArticulationEstimate, gt: ArticulationEstimate) -> dict[str, Any]:
    """Per-part and per-joint errors of ``est`` against ``gt`` (same frame).

    Returns:
        ``{"parts": {name: {rotation_error_deg, translation_error_m, within_5deg_5cm}},
        "joints": {child: {axis_angle_error_deg, axis_distance_error_m (revolute only, else
        None), state_error}}}``. Parts or joints missing from ``est`` are absent (the caller
        counts them as failures).
    """
    parts: dict[str, Any] = {}
    est_parts = {p.name: p for p in est.parts}
    for gp in gt.parts:
        ep = est_parts.get(gp.name)
        if ep is None:
            continue
        rot = rotation_error_deg(ep.pose[:3, :3], gp.pose[:3, :3])
        tra = translation_error_m(ep.pose[:3, 3], gp.pose[:3, 3])
        parts[gp.name] = {
            "rotation_error_deg": rot,
            "translation_error_m": tra,
            "within_5deg_5cm": rot <= 5.0 and tra <= 0.05,
        }
    joints: dict[str, Any] = {}
    est_joints = {j.child: j for j in est.joints}
    for g in gt.joints:
        e = est_joints.get(g.child)
        if e is None:
            continue
        joints[g.child] = {
            "axis_angle_error_deg": axis_angle_error_deg(e.axis, g.axis),
            "axis_distance_error_m": axis_distance_m(e.pivot, e.axis, g.pivot, g.axis)
            if g.type == "revolute"
            else None,
            "state_error": abs(e.state - g.state),
        }
    return {"parts": parts, "joints": joints}


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval (95 % by default) of a binomial proportion; (0, 1) when n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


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
