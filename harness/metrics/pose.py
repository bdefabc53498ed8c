"""Pose-error metrics, as pure functions.

Units: errors in degrees and metres as named; inputs are 4x4 poses and 3-vectors in one frame.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from harness.contract.types import ArticulationEstimate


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


@dataclasses.dataclass(frozen=True)
class PartErrors:
    """One part's pose errors.

    Attributes:
        rotation_error_deg: Geodesic rotation error, degrees.
        translation_error_m: Distance between the box centres, metres.
        front_error_m: Distance between the centres of the boxes' front (+x) faces, metres
            (:func:`front_centre`): the drawer's front and the lid's free edge, the face the
            camera sees and the policy grasps, where a closed drawer's hidden depth does not
            count. None in records written before it was measured.
    """

    rotation_error_deg: float
    translation_error_m: float
    front_error_m: float | None = None

    @property
    def within_5deg_5cm(self) -> bool:
        """Both within the standard 5 degree, 5 cm thresholds (inclusive)."""
        return self.rotation_error_deg <= 5.0 and self.translation_error_m <= 0.05


@dataclasses.dataclass(frozen=True)
class JointErrors:
    """One joint's errors.

    Attributes:
        axis_angle_error_deg: Sign-invariant angle between the axes, degrees.
        axis_distance_error_m: Distance between the axis lines, metres (revolute joints; None
            for prismatic ones, whose axis has no position).
        state_error: Absolute joint-state error, rad or m.
    """

    axis_angle_error_deg: float
    axis_distance_error_m: float | None
    state_error: float


@dataclasses.dataclass(frozen=True)
class ArticulationErrors:
    """Per-part and per-joint errors of an estimate; parts or joints the estimate lacks are
    absent (the aggregates count them as failures)."""

    parts: Mapping[str, PartErrors]
    joints: Mapping[str, JointErrors]

    def to_dict(self) -> dict[str, Any]:
        """The record's JSON layout (``within_5deg_5cm`` included)."""
        return {
            "parts": {
                k: {
                    "rotation_error_deg": v.rotation_error_deg,
                    "translation_error_m": v.translation_error_m,
                    "front_error_m": v.front_error_m,
                    "within_5deg_5cm": v.within_5deg_5cm,
                }
                for k, v in self.parts.items()
            },
            "joints": {k: dataclasses.asdict(v) for k, v in self.joints.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ArticulationErrors:
        """Inverse of :meth:`to_dict` (``within_5deg_5cm`` is recomputed)."""
        return cls(
            {
                k: PartErrors(
                    float(v["rotation_error_deg"]),
                    float(v["translation_error_m"]),
                    None if v.get("front_error_m") is None else float(v["front_error_m"]),
                )
                for k, v in d["parts"].items()
            },
            {
                k: JointErrors(
                    float(v["axis_angle_error_deg"]),
                    None if v["axis_distance_error_m"] is None else float(v["axis_distance_error_m"]),
                    float(v["state_error"]),
                )
                for k, v in d["joints"].items()
            },
        )


def front_centre(pose: ArrayLike, extents: ArrayLike) -> np.ndarray:
    """(3,) the centre of a part box's front (+x) face: ``pose`` (4, 4) applied to
    (``extents[0]``, 0, 0), with ``extents`` the box half-sizes."""
    t = np.asarray(pose, dtype=np.float64)
    return t[:3, 3] + t[:3, 0] * float(np.asarray(extents, dtype=np.float64)[0])


def articulation_errors(est: ArticulationEstimate, gt: ArticulationEstimate) -> ArticulationErrors:
    """Per-part and per-joint errors of ``est`` against ``gt`` (same frame).

    Parts and joints of ``gt`` missing from ``est`` are absent from the result.
    """
    parts: dict[str, PartErrors] = {}
    est_parts = {p.name: p for p in est.parts}
    for gp in gt.parts:
        ep = est_parts.get(gp.name)
        if ep is None:
            continue
        parts[gp.name] = PartErrors(
            rotation_error_deg(ep.pose[:3, :3], gp.pose[:3, :3]),
            translation_error_m(ep.pose[:3, 3], gp.pose[:3, 3]),
            translation_error_m(front_centre(ep.pose, ep.extents), front_centre(gp.pose, gp.extents)),
        )
    joints: dict[str, JointErrors] = {}
    est_joints = {j.child: j for j in est.joints}
    for g in gt.joints:
        e = est_joints.get(g.child)
        if e is None:
            continue
        joints[g.child] = JointErrors(
            axis_angle_error_deg(e.axis, g.axis),
            axis_distance_m(e.pivot, e.axis, g.pivot, g.axis) if g.type == "revolute" else None,
            abs(e.state - g.state),
        )
    return ArticulationErrors(parts, joints)
