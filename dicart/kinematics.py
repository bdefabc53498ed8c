"""Hierarchical kinematic coupling and the training targets of the kinematic heads.

A child's pose follows from the parent's pose, its joint axis and its state:

- revolute: T_child = T_parent * [R(u, theta), q - R(u, theta) q] * T_rest
- prismatic: T_child = T_parent * [I, d u] * T_rest

with u, q in the parent frame and T_rest = [I, r] the child's closed pose in the parent frame
(the categories share canonical axes between parent and child). theta comes from atan2 of the
motion axis b against its rest direction about u, so its sign survives. The result is
kinematically consistent by construction.
"""

from __future__ import annotations

import numpy as np

from harness.geometry import axis_angle_matrix, make_pose


def signed_angle(b_rest: np.ndarray, b: np.ndarray, u: np.ndarray) -> float:
    """Angle (rad) that rotates ``b_rest`` onto ``b`` about ``u`` (all (3,), camera frame)."""
    return float(np.arctan2(np.cross(b_rest, b) @ u, b_rest @ b))


def couple(
    t_parent: np.ndarray, kind: str, u: np.ndarray, q: np.ndarray, state: float, rest_offset: np.ndarray
) -> np.ndarray:
    """(4, 4) child pose from the parent pose, the joint (u, q in the camera frame) and the state."""
    r_p = t_parent[:3, :3]
    u_p = r_p.T @ u
    q_p = r_p.T @ (q - t_parent[:3, 3])
    if kind == "revolute":
        rot = axis_angle_matrix(u_p, state)
        motion = make_pose(rot, q_p - rot @ q_p)
    else:
        motion = make_pose(None, state * u_p)
    return t_parent @ motion @ make_pose(None, rest_offset)


def head_targets(
    t_parent: np.ndarray,
    t_child: np.ndarray,
    kind: str,
    u: np.ndarray,
    q: np.ndarray,
    state: float,
    centroid: np.ndarray,
) -> dict[str, np.ndarray]:
    """Targets of the kinematic heads for one joint; ``centroid`` is the cloud's.

    The axis direction is expressed in the parent's frame (``axis``: ``R_parent^T u``), so the
    estimated direction inherits the precision of the parent's diffused rotation; the pivot, the
    motion axis and the inputs are in the camera frame.
    """
    qc = q - centroid
    foot = qc - (qc @ u) * u  # the axis point nearest the centroid
    r_p = t_parent[:3, :3]
    u_p = r_p.T @ u
    q_p = r_p.T @ (q - t_parent[:3, 3])
    rel = np.linalg.inv(t_parent) @ t_child
    if kind == "revolute":
        rot = axis_angle_matrix(u_p, state)
        rest = np.linalg.inv(make_pose(rot, q_p - rot @ q_p)) @ rel
        arm = t_child[:3, 3] - q
        b = arm - (arm @ u) * u
        b /= max(np.linalg.norm(b), 1e-9)
        b_rest = axis_angle_matrix(u, -state) @ b
        rest_dir = r_p.T @ b_rest
    else:
        rest = make_pose(None, -state * u_p) @ rel
        b = u.copy()
        rest_dir = u_p.copy()
    return {
        "axis": u_p,
        "pivot": foot,
        "motion": b,
        "rest_dir": rest_dir,
        "rest_offset": rest[:3, 3],
        "slide": np.array(state if kind == "prismatic" else 0.0),
    }
