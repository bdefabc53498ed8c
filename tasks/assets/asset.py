"""The asset interface the tasks load: procedural specs and user URDFs alike."""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from tasks.assets.build import build_articulation
from tasks.assets.spec import ArticulationSpec, FloatArray, Handle


class Asset(Protocol):
    """What a task needs of an articulated object, however it was made.

    Attributes:
        category: Category name.
        instance_id: Stable identifier.
        part_names: Part names, the root first.
        part_links: Simulator link name of every part.
        part_offsets: (4, 4) part frame (amodal box centre, canonical axes) in its link frame.
        extents: (3,) half-sizes of every part's amodal box.
        child_joints: Simulator joint name that moves each child part.
        handles: Grasp annotation of every child part, in the part frame.
        closed_poses: (4, 4) every part's frame in the root part's frame with every joint closed.
    """

    @property
    def category(self) -> str: ...

    @property
    def instance_id(self) -> str: ...

    @property
    def part_names(self) -> tuple[str, ...]: ...

    @property
    def part_links(self) -> dict[str, str]: ...

    @property
    def part_offsets(self) -> dict[str, FloatArray]: ...

    @property
    def extents(self) -> dict[str, FloatArray]: ...

    @property
    def child_joints(self) -> dict[str, str]: ...

    @property
    def handles(self) -> dict[str, Handle]: ...

    @property
    def closed_poses(self) -> dict[str, FloatArray]: ...

    def build(self, scene: Any, name: str) -> Any:
        """Add the articulation to a ManiSkill scene; returns it."""
        ...


@dataclasses.dataclass(frozen=True)
class ProceduralAsset:
    """An :class:`Asset` made from a procedural :class:`ArticulationSpec`."""

    spec: ArticulationSpec

    @property
    def category(self) -> str:
        return self.spec.category

    @property
    def instance_id(self) -> str:
        return self.spec.instance_id

    @property
    def part_names(self) -> tuple[str, ...]:
        return self.spec.part_names

    @property
    def part_links(self) -> dict[str, str]:
        return {n: n for n in self.spec.part_names}

    @property
    def part_offsets(self) -> dict[str, FloatArray]:
        return {n: np.eye(4) for n in self.spec.part_names}

    @property
    def extents(self) -> dict[str, FloatArray]:
        return {link.name: link.extents for link in self.spec.links}

    @property
    def child_joints(self) -> dict[str, str]:
        return {j.child: f"{j.child}_joint" for j in self.spec.joints}

    @property
    def handles(self) -> dict[str, Handle]:
        return self.spec.handles

    @property
    def closed_poses(self) -> dict[str, FloatArray]:
        # Every procedural child hangs from the root (its link frame is the part frame).
        out = {self.spec.part_names[0]: np.eye(4)}
        for j in self.spec.joints:
            out[j.child] = j.pose_in_parent @ np.linalg.inv(j.pose_in_child)
        return out

    def build(self, scene: Any, name: str) -> Any:
        return build_articulation(scene, self.spec, name)
