"""Simulator-independent description of an articulated asset.

Generators return an :class:`ArticulationSpec`: pure data (links with box geometry, joints,
grasp annotations) from which :func:`tasks.assets.build.build_articulation` makes a SAPIEN
articulation. Every link frame is its part frame: the centre of the part's amodal box with the
category's canonical axes, so a link's world pose *is* the part's ground-truth pose.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Shape = Literal["box", "capsule"]


@dataclasses.dataclass(frozen=True)
class Geom:
    """One collision-and-visual primitive in its link frame.

    Attributes:
        shape: ``box`` (half_size = three half-extents) or ``capsule`` (along x; half_size =
            (half length, radius, radius)).
        half_size: (3,) metres.
        pose: (4, 4) pose in the link frame.
        grasp: True for geometry a gripper is meant to hold (handles); gets high friction.
    """

    shape: Shape
    half_size: FloatArray
    pose: FloatArray
    grasp: bool = False


@dataclasses.dataclass(frozen=True)
class LinkSpec:
    """A rigid link. ``extents`` are the half-sizes of the part's amodal box."""

    name: str
    geoms: tuple[Geom, ...]
    extents: FloatArray
    color: tuple[float, float, float, float]
    density: float = 400.0


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """A one-DoF joint; the joint frame's x axis is the motion axis.

    Attributes:
        parent: Parent link name.
        child: Child link name.
        type: ``prismatic`` or ``revolute``.
        pose_in_parent: (4, 4) joint frame in the parent link frame.
        pose_in_child: (4, 4) joint frame in the child link frame.
        limits: (lower, upper) joint limits, m or rad; 0 = closed.
        friction: Joint friction coefficient (SAPIEN/PhysX).
        damping: Joint damping (passive drive with zero stiffness), N s/m or N m s/rad.
    """

    parent: str
    child: str
    type: Literal["prismatic", "revolute"]
    pose_in_parent: FloatArray
    pose_in_child: FloatArray
    limits: tuple[float, float]
    friction: float
    damping: float


@dataclasses.dataclass(frozen=True)
class Handle:
    """Where a gripper takes hold of a part, in that part's frame.

    Attributes:
        part: Part name.
        center: (3,) centre of the grasp region, metres.
        axis: (3,) unit direction along the graspable bar or edge.
        normal: (3,) unit direction the gripper approaches *against* (points out of the part,
            towards the robot).
        length: Length of the graspable region, metres.
        thickness: Size the fingers close on, metres.
        clearance: Free space behind the grasp region (between bar and panel), metres.
    """

    part: str
    center: FloatArray
    axis: FloatArray
    normal: FloatArray
    length: float
    thickness: float
    clearance: float


@dataclasses.dataclass(frozen=True)
class ArticulationSpec:
    """A complete articulated instance.

    Attributes:
        category: ``drawer`` or ``laptop``.
        instance_id: Stable identifier (split and generator seed).
        links: Links, the root (parent part) first.
        joints: Joints, in the order of the child parts.
        handles: Grasp annotation per child part name.
        params: The generator parameters, JSON-able, for provenance.
    """

    category: str
    instance_id: str
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]
    handles: dict[str, Handle]
    params: dict[str, float | int | str]

    @property
    def part_names(self) -> tuple[str, ...]:
        """Part names, root first."""
        return tuple(link.name for link in self.links)

    def link(self, name: str) -> LinkSpec:
        """The link called ``name``."""
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(f"no link {name!r} in {self.instance_id}; links are {self.part_names}")
