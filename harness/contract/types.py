"""The data types every apeloop package speaks.

Frames: every pose is a 4x4 homogeneous matrix. An estimator works in the camera frame
(OpenCV: x right, y down, z forward); the harness maps estimates to the world frame with the
camera extrinsics. Units are metres and radians.

``Part``
    One rigid part: the pose of the centre of its amodal bounding box, with the category's
    canonical axes, and the box half-sizes.
``Joint``
    A one-DoF joint between a parent and a child part: type, unit axis direction ``axis``,
    ``pivot`` (a point on the axis; meaningful for revolute joints), state (rad or m, 0 = closed)
    and limits.
``ArticulationEstimate``
    A category name, its parts (parent first) and joints. Ground truth from the tasks uses the
    same type. Construction validates every number; invalid input raises :class:`ContractError`.
``Goal``
    What the task asks for: the part to open and by how much.
``Observation``
    Everything an estimator may see: depth, instance mask, camera intrinsics and extrinsics,
    category, the task goal and a convenience point cloud. No ground truth.
``RobotState``
    What a policy may read of the robot: joint positions, the tool centre point, the base pose.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from harness.contract.errors import ContractError
from harness.contract.geometry import aligning_rotation, backproject, invert_pose, is_rotation, transform_points

JointType = Literal["revolute", "prismatic"]
JOINT_TYPES: tuple[str, ...] = ("revolute", "prismatic")


def _finite(name: str, value: Any, shape: tuple[int, ...]) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ContractError(f"{name}: not numeric ({exc})") from exc
    if arr.shape != shape:
        raise ContractError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ContractError(f"{name}: contains NaN or infinity: {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _check_pose(name: str, pose: Any) -> NDArray[np.float64]:
    arr = _finite(name, pose, (4, 4))
    if not np.allclose(arr[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise ContractError(f"{name}: last row must be [0, 0, 0, 1], got {arr[3].tolist()}")
    if not is_rotation(arr[:3, :3], tol=1e-3):
        raise ContractError(f"{name}: rotation block is not orthonormal with det +1")
    return arr


@dataclasses.dataclass(frozen=True)
class Part:
    """One rigid part.

    Attributes:
        name: Part name within the category (``body``, ``drawer_0``, ``base``, ``lid``...).
        pose: (4, 4) pose of the amodal box centre, canonical axes.
        extents: (3,) box half-sizes along the canonical axes, metres, all > 0.
    """

    name: str
    pose: NDArray[np.float64]
    extents: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not self.name:
            raise ContractError("Part.name must be a non-empty string")
        object.__setattr__(self, "pose", _check_pose(f"part {self.name!r} pose", self.pose))
        ext = _finite(f"part {self.name!r} extents", self.extents, (3,))
        if np.any(ext <= 0):
            raise ContractError(f"part {self.name!r} extents must be > 0, got {ext.tolist()}")
        object.__setattr__(self, "extents", ext)

    def transformed(self, t: NDArray[np.float64]) -> Part:
        """This part with its pose left-multiplied by the (4, 4) pose ``t``."""
        return Part(self.name, t @ self.pose, self.extents)


@dataclasses.dataclass(frozen=True)
class Joint:
    """A one-DoF joint.

    Attributes:
        parent: Parent part name.
        child: Child part name.
        type: ``revolute`` or ``prismatic``.
        axis: (3,) unit axis direction; positive motion along or about it opens.
        pivot: (3,) a point on the axis, metres (for prismatic joints any point; kept for
            symmetry).
        state: Joint state, rad or m, 0 = closed.
        limits: (2,) lower and upper limit of the state.
    """

    parent: str
    child: str
    type: JointType
    axis: NDArray[np.float64]
    pivot: NDArray[np.float64]
    state: float
    limits: NDArray[np.float64]

    def __post_init__(self) -> None:
        label = f"joint {self.parent!r}->{self.child!r}"
        if self.type not in JOINT_TYPES:
            raise ContractError(f"{label}: type {self.type!r} is not one of {JOINT_TYPES}")
        axis = _finite(f"{label} axis", self.axis, (3,))
        if abs(np.linalg.norm(axis) - 1.0) > 1e-4:
            raise ContractError(f"{label}: axis must be unit length, got norm {np.linalg.norm(axis):.6f}")
        object.__setattr__(self, "axis", axis)
        object.__setattr__(self, "pivot", _finite(f"{label} pivot", self.pivot, (3,)))
        state = float(_finite(f"{label} state", self.state, ()))
        object.__setattr__(self, "state", state)
        limits = _finite(f"{label} limits", self.limits, (2,))
        if limits[0] > limits[1]:
            raise ContractError(f"{label}: limits must be ordered, got {limits.tolist()}")
        object.__setattr__(self, "limits", limits)

    def transformed(self, t: NDArray[np.float64]) -> Joint:
        """This joint with axis and pivot mapped by the (4, 4) pose ``t``."""
        r = np.asarray(t)[:3, :3]
        return dataclasses.replace(self, axis=r @ self.axis, pivot=r @ self.pivot + np.asarray(t)[:3, 3])


def _turned(pose: NDArray[np.float64], rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """``pose`` with its orientation left-multiplied by ``rotation``, its position kept."""
    out = np.array(pose, dtype=np.float64)
    out[:3, :3] = rotation @ out[:3, :3]
    return out


@dataclasses.dataclass(frozen=True)
class ArticulationEstimate:
    """An articulated object's parts and joints (estimate or ground truth).

    Attributes:
        category: Category name (a :class:`~harness.contract.categories.CategorySpec` name).
        parts: Parts, the parent (root) first.
        joints: Joints; each names parts that exist, the child is never the root.
        diagnostics: Free-form estimator diagnostics (latency, hypotheses...), JSON-able.
    """

    category: str
    parts: tuple[Part, ...]
    joints: tuple[Joint, ...]
    diagnostics: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "parts", tuple(self.parts))
        object.__setattr__(self, "joints", tuple(self.joints))
        if not self.parts:
            raise ContractError(f"{self.category}: an estimate needs at least one part")
        for p in self.parts:
            if not isinstance(p, Part):
                raise ContractError(f"{self.category}: parts must be Part, got {type(p).__name__}")
        names = [p.name for p in self.parts]
        if len(set(names)) != len(names):
            raise ContractError(f"{self.category}: duplicate part names {names}")
        for j in self.joints:
            if not isinstance(j, Joint):
                raise ContractError(f"{self.category}: joints must be Joint, got {type(j).__name__}")
            for n in (j.parent, j.child):
                if n not in names:
                    raise ContractError(f"{self.category}: joint names unknown part {n!r}; parts are {names}")
            if j.child == names[0]:
                raise ContractError(f"{self.category}: the root part {names[0]!r} cannot be a joint child")

    def part(self, name: str) -> Part:
        """The part called ``name``; :class:`ContractError` naming the valid parts otherwise."""
        for p in self.parts:
            if p.name == name:
                return p
        raise ContractError(f"no part {name!r}; parts are {[p.name for p in self.parts]}")

    def joint_of(self, child: str) -> Joint:
        """The joint whose child is ``child``."""
        for j in self.joints:
            if j.child == child:
                return j
        raise ContractError(f"no joint moves part {child!r}; children are {[j.child for j in self.joints]}")

    def transformed(self, t: NDArray[np.float64]) -> ArticulationEstimate:
        """The whole articulation mapped by the (4, 4) pose ``t`` (e.g. camera to world)."""
        t = _check_pose("transform", t)
        return ArticulationEstimate(
            self.category,
            tuple(p.transformed(t) for p in self.parts),
            tuple(j.transformed(t) for j in self.joints),
            dict(self.diagnostics),
        )

    def leveled(self, up: NDArray[np.float64]) -> ArticulationEstimate:
        """This articulation turned upright: every orientation (parts and joint axes) rotated by
        the smallest rotation that brings the root's canonical z axis onto ``up`` (a direction in
        this estimate's frame), every position and pivot kept. The support prior of objects that
        stand on a table (every category's root has z up, ``docs/design.md``); the correction,
        degrees, is added to the diagnostics as ``leveled_deg``."""
        c = aligning_rotation(self.parts[0].pose[:3, 2], up)
        parts = tuple(Part(p.name, _turned(p.pose, c), p.extents) for p in self.parts)
        joints = tuple(dataclasses.replace(j, axis=c @ j.axis) for j in self.joints)
        degrees = float(np.degrees(np.arccos(np.clip((np.trace(c) - 1.0) / 2.0, -1.0, 1.0))))
        return ArticulationEstimate(self.category, parts, joints, {**self.diagnostics, "leveled_deg": degrees})

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict; :meth:`from_dict` inverts it exactly."""
        return {
            "category": self.category,
            "parts": [{"name": p.name, "pose": p.pose.tolist(), "extents": p.extents.tolist()} for p in self.parts],
            "joints": [
                {
                    "parent": j.parent,
                    "child": j.child,
                    "type": j.type,
                    "axis": j.axis.tolist(),
                    "pivot": j.pivot.tolist(),
                    "state": j.state,
                    "limits": j.limits.tolist(),
                }
                for j in self.joints
            ],
            "diagnostics": dict(self.diagnostics),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ArticulationEstimate:
        """Rebuild from :meth:`to_dict` output; validates like the constructor."""
        try:
            return cls(
                category=d["category"],
                parts=tuple(Part(p["name"], p["pose"], p["extents"]) for p in d["parts"]),
                joints=tuple(
                    Joint(j["parent"], j["child"], j["type"], j["axis"], j["pivot"], j["state"], j["limits"])
                    for j in d["joints"]
                ),
                diagnostics=dict(d.get("diagnostics", {})),
            )
        except KeyError as exc:
            raise ContractError(f"articulation dict lacks key {exc}") from exc


@dataclasses.dataclass(frozen=True)
class Goal:
    """What the task asks for: open ``target_part`` by at least ``amount`` (m or rad) beyond
    its state at the start of the episode."""

    target_part: str
    amount: float

    def __post_init__(self) -> None:
        if not self.target_part:
            raise ContractError("Goal.target_part must be a non-empty part name")
        object.__setattr__(self, "amount", float(_finite("goal amount", self.amount, ())))


@dataclasses.dataclass(frozen=True)
class Observation:
    """What an estimator receives. Nothing here is ground truth.

    Attributes:
        depth: (H, W) float32 depth in metres along the camera z axis; 0 where nothing was hit.
        mask: (H, W) bool instance mask of the object.
        intrinsics: (3, 3) OpenCV camera matrix.
        extrinsics: (4, 4) world-to-camera pose, OpenCV convention.
        category: Category name.
        goal: The task goal.
        points: (N, 3) float32 masked object points, camera frame, metres.
    """

    depth: NDArray[np.float32]
    mask: NDArray[np.bool_]
    intrinsics: NDArray[np.float64]
    extrinsics: NDArray[np.float64]
    category: str
    goal: Goal
    points: NDArray[np.float32]

    def __post_init__(self) -> None:
        depth = np.asarray(self.depth)
        if depth.ndim != 2 or depth.size == 0:
            raise ContractError(f"depth must be a non-empty (H, W) image, got shape {depth.shape}")
        if not np.all(np.isfinite(depth)):
            raise ContractError("depth contains NaN or infinity")
        mask = np.asarray(self.mask)
        if mask.shape != depth.shape or mask.dtype != np.bool_:
            raise ContractError(f"mask must be bool of shape {depth.shape}, got {mask.dtype} {mask.shape}")
        _finite("intrinsics", self.intrinsics, (3, 3))
        _check_pose("extrinsics", self.extrinsics)
        pts = np.asarray(self.points)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ContractError(f"points must be (N, 3), got {pts.shape}")

    @property
    def up(self) -> NDArray[np.float64]:
        """(3,) the world's up (against gravity) in the camera frame: what a calibrated camera
        tells a robot, not ground truth about the object."""
        return np.asarray(self.extrinsics, dtype=np.float64)[:3, 2].copy()

    @property
    def camera_to_world(self) -> NDArray[np.float64]:
        """(4, 4) camera-to-world pose (inverse of the extrinsics)."""
        return invert_pose(self.extrinsics)

    def world_points(self) -> NDArray[np.float64]:
        """(M, 3) every masked pixel with depth back-projected, world frame, metres: the full
        resolution cloud (``points`` holds a sample of it, in the camera frame)."""
        return transform_points(self.camera_to_world, backproject(self.depth, self.intrinsics, self.mask))


@dataclasses.dataclass(frozen=True)
class RobotState:
    """What a policy may read of the robot (world frame), never of the object.

    Attributes:
        qpos: (9,) joint positions: seven arm joints (rad), then the two fingers (m).
        tcp: (3,) tool centre point position, metres.
        base_pose: (4, 4) pose of the robot base.
    """

    qpos: NDArray[np.float64]
    tcp: NDArray[np.float64]
    base_pose: NDArray[np.float64]

    def __post_init__(self) -> None:
        # Built every control step from the simulator's own values: shapes and finiteness are
        # checked, the base pose's rotation (read from the simulator) is not re-verified.
        object.__setattr__(self, "qpos", _finite("RobotState.qpos", self.qpos, (9,)))
        object.__setattr__(self, "tcp", _finite("RobotState.tcp", self.tcp, (3,)))
        base = _finite("RobotState.base_pose", self.base_pose, (4, 4))
        if not (base[3, 3] == 1.0 and not base[3, :3].any()):
            raise ContractError(f"RobotState.base_pose: last row must be [0, 0, 0, 1], got {base[3].tolist()}")
        object.__setattr__(self, "base_pose", base)

    @property
    def arm(self) -> NDArray[np.float64]:
        """(7,) arm joint positions, rad."""
        return self.qpos[:7]

    @property
    def finger_gap(self) -> float:
        """Opening between the fingers, metres (summed in single precision, as simulated)."""
        return float(np.float32(self.qpos[7]) + np.float32(self.qpos[8]))
