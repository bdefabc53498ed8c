"""Categories: the facts about an object category that tasks, estimators, policies, training
and reports all read from one place.

Part naming and ordering rules (every category): the parent (root) part comes first, then its
children in a fixed order; every child hangs from the root on one joint of the category's
joint type; joint states are 0 when closed and grow as the part opens.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from harness.contract.errors import ContractError
from harness.contract.types import JOINT_TYPES, JointType


@dataclasses.dataclass(frozen=True)
class CategorySpec:
    """One object category.

    Attributes:
        name: Category name, as estimates and observations carry it (``drawer``).
        task_id: The registered task that evaluates this category (``OpenDrawer-v2``).
        parts: Part names, the root first.
        joint_type: Type of every child's joint.
        joint_limits: (lower, upper) state range an estimator may report (m or rad).
        success_amount: Default opening the task counts as success (m or rad, beyond the
            target's initial state).
        success_rule: The task's success condition, in words (for reports and docs).
    """

    name: str
    task_id: str
    parts: tuple[str, ...]
    joint_type: JointType
    joint_limits: tuple[float, float]
    success_amount: float
    success_rule: str

    def __post_init__(self) -> None:
        if len(self.parts) < 2 or len(set(self.parts)) != len(self.parts):
            raise ContractError(
                f"category {self.name!r}: needs a root and children with distinct names, got {self.parts}"
            )
        if self.joint_type not in JOINT_TYPES:
            raise ContractError(f"category {self.name!r}: joint type {self.joint_type!r} is not one of {JOINT_TYPES}")
        if not self.joint_limits[0] < self.joint_limits[1]:
            raise ContractError(f"category {self.name!r}: joint limits must be ordered, got {self.joint_limits}")

    @property
    def root(self) -> str:
        """The parent part's name."""
        return self.parts[0]

    @property
    def children(self) -> tuple[str, ...]:
        """The movable parts, in order."""
        return self.parts[1:]


DRAWER = CategorySpec(
    name="drawer",
    task_id="OpenDrawer-v2",
    parts=("body", "drawer_0", "drawer_1", "drawer_2"),
    joint_type="prismatic",
    joint_limits=(0.0, 0.4),
    success_amount=0.15,
    success_rule="the target drawer moved out by >= 0.15 m and no other drawer by more than 0.02 m",
)
"""A cabinet body with three stacked drawers (top to bottom), sliding along the body's +x."""

LAPTOP = CategorySpec(
    name="laptop",
    task_id="OpenLaptop-v2",
    parts=("base", "lid"),
    joint_type="revolute",
    joint_limits=(0.0, float(np.deg2rad(150.0))),
    success_amount=float(np.deg2rad(110.0)),
    success_rule="the lid angle reached >= 110 degrees",
)
"""A laptop base and its lid on a hinge along the base's back edge; 0 rad = closed."""

VIEWPOINTS = ("rig", "wide")
"""Camera presets of apeloop's tasks (``viewpoint=``): ``rig``, a camera fixed to the robot's table
(the closed-loop default), and ``wide``, viewpoints drawn around the object (for estimator
benchmarks); one list for the tasks and the harness's run configuration."""
