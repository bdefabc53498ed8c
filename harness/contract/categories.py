"""Categories: the facts about an object category that tasks, estimators, policies, training
and reports all read from one place.

Part naming and ordering rules: ``docs/parts.md`` (the one place they are written down). In
short: the parent (root) part comes first, then its children in the category's order; an object
has the first ``n`` children of its category, ``min_children <= n <= len(children)``; every
child hangs from the root on one joint of the category's joint type; joint states are 0 when
closed and grow as the part opens.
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
        parts: Part names, the root first, then every child an object of the category may
            have, in order (an object has a prefix of them: see :meth:`layout`).
        joint_type: Type of every child's joint.
        joint_limits: (lower, upper) state range an estimator may report (m or rad).
        success_amount: Default opening the task counts as success (m or rad, beyond the
            target's initial state).
        success_rule: The task's success condition, in words (for reports and docs).
        min_children: The fewest children an object of the category has (default: all of
            ``parts[1:]``, a fixed layout).
    """

    name: str
    task_id: str
    parts: tuple[str, ...]
    joint_type: JointType
    joint_limits: tuple[float, float]
    success_amount: float
    success_rule: str
    min_children: int | None = None

    def __post_init__(self) -> None:
        if len(self.parts) < 2 or len(set(self.parts)) != len(self.parts):
            raise ContractError(
                f"category {self.name!r}: needs a root and children with distinct names, got {self.parts}"
            )
        if self.joint_type not in JOINT_TYPES:
            raise ContractError(f"category {self.name!r}: joint type {self.joint_type!r} is not one of {JOINT_TYPES}")
        if not self.joint_limits[0] < self.joint_limits[1]:
            raise ContractError(f"category {self.name!r}: joint limits must be ordered, got {self.joint_limits}")
        if self.min_children is None:
            object.__setattr__(self, "min_children", len(self.children))
        if not 1 <= int(self.min_children) <= len(self.children):  # type: ignore[arg-type]
            raise ContractError(
                f"category {self.name!r}: min_children must be within [1, {len(self.children)}], got {self.min_children}"
            )

    @property
    def child_counts(self) -> range:
        """The numbers of children an object of this category may have."""
        return range(int(self.min_children), len(self.children) + 1)  # type: ignore[arg-type]

    @property
    def root(self) -> str:
        """The parent part's name."""
        return self.parts[0]

    @property
    def children(self) -> tuple[str, ...]:
        """Every child part an object of the category may have, in order."""
        return self.parts[1:]

    @property
    def counts(self) -> str:
        """:attr:`child_counts` in words (``1 to 4``, or ``1``)."""
        lo, hi = self.child_counts.start, self.child_counts.stop - 1
        return str(lo) if lo == hi else f"{lo} to {hi}"

    def layout(self, n_children: int) -> tuple[str, ...]:
        """The part names of an object with ``n_children`` children: the root and the first
        ``n_children`` children; :class:`ContractError` outside :attr:`child_counts`."""
        if n_children not in self.child_counts:
            raise ContractError(f"a {self.name} has {self.counts} movable part(s), not {n_children}")
        return self.parts[: 1 + n_children]

    def layout_problem(self, names: tuple[str, ...] | list[str]) -> str | None:
        """Why ``names`` are not the parts of an object of this category; None if they are."""
        n = len(names) - 1
        if n not in self.child_counts:
            return f"a {self.name} has {self.counts} movable part(s), these parts name {max(n, 0)}: {', '.join(names)}"
        if tuple(names) != self.parts[: 1 + n]:
            expected = ", ".join(self.parts[: 1 + n])
            return f"a {self.name} with {n} movable part(s) has the parts {expected}, not {', '.join(names)}"
        return None


DRAWER = CategorySpec(
    name="drawer",
    task_id="OpenDrawer-v2",
    parts=("body", "drawer_0", "drawer_1", "drawer_2", "drawer_3"),
    joint_type="prismatic",
    joint_limits=(0.0, 0.4),
    success_amount=0.15,
    success_rule="the target drawer moved out by >= 0.15 m and no other drawer by more than 0.02 m",
    min_children=1,
)
"""A cabinet body with one to four drawers, sliding along the body's +x, named top to bottom, then
left to right as seen from the front (``docs/parts.md``); doors and other movable parts are
kept closed and are not parts."""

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
