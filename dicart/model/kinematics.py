"""Hierarchical kinematic coupling, and the training targets of the kinematic heads and their loss.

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
import torch
import torch.nn.functional as F

from harness.contract.geometry import axis_angle_matrix, make_pose

HEAD_KEYS = ("axis", "pivot", "motion", "rest_dir", "rest_offset", "slide")
"""The kinematic heads with one output per joint (:func:`head_targets`' keys)."""


def signed_angle(b_rest: np.ndarray, b: np.ndarray, u: np.ndarray) -> float:
    """Angle (rad) that rotates ``b_rest`` onto ``b`` about ``u`` (all (3,), camera frame)."""
    return float(np.arctan2(np.cross(b_rest, b) @ u, b_rest @ b))


def couple(
    t_parent: np.ndarray, kind: str, u: np.ndarray, q: np.ndarray, state: float, rest_offset: np.ndarray
) -> np.ndarray:
    """The child's pose from its parent's and its joint.

    Args:
        t_parent: (4, 4) parent pose, camera frame.
        kind: ``revolute`` or ``prismatic``.
        u: (3,) unit joint axis, camera frame.
        q: (3,) a point on the axis, camera frame, metres.
        state: Joint state, rad (revolute) or m (prismatic).
        rest_offset: (3,) the child's closed-state box centre in the parent's frame, metres.

    Returns:
        (4, 4) child pose, camera frame.
    """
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
    """Targets of the kinematic heads for one joint (the inverse of :func:`couple`).

    The axis direction is expressed in the parent's frame (``axis``: ``R_parent^T u``), so the
    estimated direction inherits the precision of the parent's diffused rotation; the pivot, the
    motion axis and the inputs are in the camera frame.

    Args:
        t_parent: (4, 4) parent pose, camera frame.
        t_child: (4, 4) child pose, camera frame.
        kind: ``revolute`` or ``prismatic``.
        u: (3,) unit joint axis, camera frame.
        q: (3,) a point on the axis, camera frame, metres.
        state: Joint state, rad or m.
        centroid: (3,) the point cloud's centroid, camera frame, metres.

    Returns:
        ``axis`` (3,) u in the parent's frame; ``pivot`` (3,) the axis point nearest the
        centroid, relative to it; ``motion`` (3,) the motion axis b (revolute: the child's
        direction from the axis, perpendicular to u; prismatic: u); ``rest_dir`` (3,) b at
        state 0 in the parent's frame; ``rest_offset`` (3,) the closed child's box centre in
        the parent's frame; ``slide`` () the prismatic state (0 for revolute joints).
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


def direction_loss(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """Mean Euclidean distance of unit vectors (..., 3), 2 sin(angle / 2): linear in the angle
    near the optimum (1 - cos is quadratic there, and its vanishing gradient left directions at
    a few degrees) and monotone in it, so it has no local minimum on the sphere but the target
    (an L1 distance has them, the antipode of an axis-aligned target among them). With ``mask``
    (the leading dimensions, 1 where the vector counts), the mean over the counted ones."""
    return _mean((a - b).norm(dim=-1), mask)


def _mean(x: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """The mean of ``x``; with ``mask`` (x's leading dimensions), over the masked-in entries."""
    if mask is None:
        return x.mean()
    m = mask.to(x.dtype).reshape(*mask.shape, *([1] * (x.dim() - mask.dim()))).expand_as(x)
    return (x * m).sum() / m.sum().clamp(min=1.0)


def _l1(a: torch.Tensor, b: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    return F.l1_loss(a, b) if mask is None else _mean((a - b).abs(), mask)


def kin_loss(
    pred: dict[str, torch.Tensor],
    batch: dict[str, torch.Tensor],
    kind: str,
    rot_weight: float = 0.0,
    present: torch.Tensor | None = None,
) -> torch.Tensor:
    """Regression loss of the kinematic heads against their targets.

    Args:
        pred: :meth:`DICArtNet.kinematics` of a batch of B samples.
        batch: The batch's targets (:func:`dicart.trainer.prepare`: the :func:`head_targets`
            stacked, ``extents`` and the part rotations ``rot`` (B, P, 3, 3)).
        kind: The joint type.
        rot_weight: Weight of the distance of ``pred["rot6"]`` (if there) to the parent's
            first two rotation columns.
        present: (B, P) 1 where the sample has the part (a slots network): a missing child's
            joint and extents are left out of the means.

    Returns:
        A scalar: direction losses of the unit vectors, L1 of the rest.
    """
    parts = present
    joints = None if parts is None else parts[:, 1:]
    loss = (
        direction_loss(pred["axis"], batch["axis"], joints)
        + _l1(pred["pivot"], batch["pivot"], joints)
        + _l1(pred["rest_offset"], batch["rest_offset"], joints)
    )
    loss = loss + _l1(pred["extents"], batch["extents"], parts)
    if kind == "revolute":
        loss = (
            loss
            + direction_loss(pred["motion"], batch["motion"], joints)
            + direction_loss(pred["rest_dir"], batch["rest_dir"], joints)
        )
    else:
        loss = loss + _l1(pred["slide"], batch["slide"], joints)
    if "rot6" in pred:  # the parent's first two rotation columns, camera frame
        target = batch["rot"][:, 0, :, :2].transpose(1, 2).reshape(-1, 6).to(pred["rot6"].dtype)  # (B, 6)
        loss = loss + rot_weight * (pred["rot6"] - target).norm(dim=-1).mean()
    return loss
