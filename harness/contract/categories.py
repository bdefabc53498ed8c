"""Categories: the facts about an object category that tasks, estimators, policies, training
and reports all read from one place, and its *kit*: where the code that is particular to the
category lives.

A category is one :class:`CategorySpec`, named by one entry point of the group
``apeloop.categories`` (apeloop's own: ``tasks.kits.drawer:DRAWER``, ``tasks.kits.laptop:LAPTOP``).
Besides the facts (parts, joint type and limits, the success amount) it names, as
``"module:attr"`` references imported only when a layer needs them (so this module stays a leaf
and an estimator's process never imports the simulator):

- ``generators``: the procedural instances, per split family (:mod:`tasks.assets.splits`);
- ``importer``: the PartNet-Mobility importer's rules (:class:`tasks.assets.import_rules.ImportRules`);
- ``success``: the success rule the task's ``evaluate`` applies (:mod:`tasks.success`);
- ``strategy``: how the grasp-and-pull policy manipulates the target part (:mod:`policies.strategies`);
- ``mean_pose``: the ``mean-pose`` estimator's statistics file (a package resource).

Part naming and ordering rules: ``docs/parts.md`` (the one place they are written down). In
short: the parent (root) part comes first, then its children in the category's order; an object
has the first ``n`` children of its category, ``min_children <= n <= len(children)``; every
child hangs from the root on one joint of the category's joint type; joint states are 0 when
closed and grow as the part opens.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.resources
from collections.abc import Mapping
from pathlib import Path
from typing import Any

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
        strategy: ``"module:attr"`` of the policy's manipulation strategy for the target part
            (``policies.strategies:pull_handle``).
        success: ``"module:attr"`` of the success rule (``tasks.success:slide_rule``): called
            as ``rule(states, initial, index, amount, unstable, options)`` and returning
            (success, extra info values).
        generators: Per split family (``""``: the classic splits, ``varied``...), the seed salt
            and ``"module:attr"`` of the generator ``generate(rng, instance_id)``; the classic
            family's salt is the category's (see :mod:`tasks.assets.splits`). Empty: no
            procedural instances (user assets only).
        importer: ``"module:attr"`` of the PartNet-Mobility importer's rules, or None (the
            importer does not take the category).
        mean_pose: ``"package:relative/path"`` of the shipped ``mean-pose`` statistics, or None.
    """

    name: str
    task_id: str
    parts: tuple[str, ...]
    joint_type: JointType
    joint_limits: tuple[float, float]
    success_amount: float
    success_rule: str
    min_children: int | None = None
    strategy: str = ""
    success: str = ""
    generators: Mapping[str, tuple[int, str]] = dataclasses.field(default_factory=dict, hash=False, compare=False)
    importer: str | None = None
    mean_pose: str | None = None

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

    def load(self, field: str) -> Any:
        """Import what the kit's reference ``field`` (``strategy``, ``success``, ``importer``)
        names; :class:`ContractError` saying which category and reference when it cannot."""
        ref = getattr(self, field)
        if not ref:
            raise ContractError(f"category {self.name!r} names no {field}")
        return load_reference(ref, f"category {self.name!r}: {field}")

    def generator(self, family: str = "") -> tuple[int, Any]:
        """(seed salt, generator function) of a split family (``""``: the classic splits)."""
        if family not in self.generators:
            raise ContractError(
                f"category {self.name!r} has no {family or 'procedural'!r} instances; its families: "
                f"{sorted(self.generators) or 'none'}"
            )
        salt, ref = self.generators[family]
        return salt, load_reference(ref, f"category {self.name!r}: generator {family!r}")

    def mean_pose_path(self) -> Path | None:
        """The shipped ``mean-pose`` statistics file of the category, or None."""
        if not self.mean_pose:
            return None
        package, _, rel = self.mean_pose.partition(":")
        try:
            return Path(str(importlib.resources.files(package) / rel))
        except (ImportError, TypeError) as exc:
            raise ContractError(f"category {self.name!r}: mean_pose {self.mean_pose!r}: {exc}") from exc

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


VIEWPOINTS = ("rig", "wide")
"""Camera presets of apeloop's tasks (``viewpoint=``): ``rig``, a camera fixed to the robot's table
(the closed-loop default), and ``wide``, viewpoints drawn around the object (for estimator
benchmarks); one list for the tasks and the harness's run configuration."""


def load_reference(ref: str, what: str) -> Any:
    """The object a ``"module:attr"`` reference names; :class:`ContractError` naming ``what``."""
    module, _, attr = ref.partition(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ContractError(f"{what}: cannot import {ref!r}: {exc}") from exc
