"""What a task knows that no estimator may see, and what decides its episodes.

:class:`Evaluation` is the part of :class:`tasks.base.ArticulatedTaskEnv` that reads the
simulator's truth: the ground-truth articulation (world frame), the ``info`` of every step (the
ground truth as arrays, ``progress``, ``unstable``) and the verdict, by the success rule the
category's kit names (:attr:`harness.contract.CategorySpec.success`) with the task's own options
(:meth:`Evaluation.success_options`).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch

from harness.contract import ArticulationEstimate, CategorySpec, Joint, Part
from tasks.assets.asset import Asset
from tasks.assets.build import world_pose
from tasks.placement import beyond_limits
from tasks.success import SuccessRule


class Evaluation:
    """Ground truth, step info and success of an articulated-object task (a mixin of
    :class:`tasks.base.ArticulatedTaskEnv`, which sets the attributes below)."""

    category: ClassVar[CategorySpec]
    success_amount: float
    asset: Asset
    object: Any
    target_part: str
    _joint_index: dict[str, int]
    _limits: np.ndarray
    _initial_state: np.ndarray
    gpu_sim_enabled: bool

    def joint_states(self) -> np.ndarray:
        raise NotImplementedError

    def progress(self) -> float:
        raise NotImplementedError

    def success_options(self) -> dict[str, float]:
        """The task's options of its category's success rule (the drawer's ``other_tolerance``);
        none by default."""
        return {}

    def _success_rule(self) -> SuccessRule:
        rule = self.__dict__.get("_rule")
        if rule is None:
            rule = self.__dict__["_rule"] = self.category.load("success")
        return rule  # type: ignore[no-any-return]

    def evaluate(self) -> dict[str, torch.Tensor]:
        """``success`` by the kit's rule, ``fail`` (a blow-up, never a success), the rule's extra
        values (``other_motion``, ``lid_angle``...) and the step's ground truth."""
        info = self._info_arrays()
        unstable = bool(info["unstable"][0])
        success, extra = self._success_rule()(
            self.joint_states(),
            self._initial_state,
            self._joint_index[self.target_part],
            self.success_amount,
            unstable,
            self.success_options(),
        )
        return {
            "success": torch.tensor([success]),
            "fail": torch.tensor([unstable]),
            **{k: torch.tensor([v]) for k, v in extra.items()},
            **info,
        }

    def _ground_truth_arrays(self) -> dict[str, np.ndarray]:
        """The ground truth as plain arrays, world frame: ``poses`` (P, 4, 4) of the parts, and
        ``axes``, ``pivots`` (J, 3) and ``states`` (J,) of the child joints, in part order.

        Read with no checks: :meth:`evaluate` puts it in ``info`` at every control step. On the
        CPU simulation the poses come straight from PhysX (two orders of magnitude cheaper than
        ManiSkill's batched wrappers).
        """
        cpu = not self.gpu_sim_enabled
        names = self.asset.part_names
        links = [self.object.links_map[self.asset.part_links[n]] for n in names]
        active = self.object.active_joints
        joints = [active[self._joint_index[n]] for n in names[1:]]
        link_poses = [link._objs[0].entity_pose if cpu else link.pose for link in links]
        joint_poses = [j._objs[0].get_global_pose() if cpu else j.get_global_pose() for j in joints]
        poses = np.stack([world_pose(t) @ self.asset.part_offsets[n] for t, n in zip(link_poses, names, strict=True)])
        frames = np.stack([world_pose(t) for t in joint_poses]).reshape(-1, 4, 4)
        states = self.joint_states()[[self._joint_index[n] for n in names[1:]]]
        return {"poses": poses, "axes": frames[:, :3, 0], "pivots": frames[:, :3, 3], "states": states}

    def ground_truth(self) -> ArticulationEstimate:
        """Ground-truth articulation, world frame (privileged: the harness decides who sees it)."""
        gt = self._ground_truth_arrays()
        names = self.asset.part_names
        parts = tuple(Part(n, gt["poses"][k], self.asset.extents[n]) for k, n in enumerate(names))
        joints = []
        active = self.object.active_joints
        for k, name in enumerate(names[1:]):
            i = self._joint_index[name]
            kind = "revolute" if "revolute" in str(active[i].type[0]) else "prismatic"
            joints.append(
                Joint(names[0], name, kind, gt["axes"][k], gt["pivots"][k], float(gt["states"][k]), self._limits[i])  # type: ignore[arg-type]
            )
        return ArticulationEstimate(self.category.name, parts, tuple(joints))

    def _info_arrays(self) -> dict[str, torch.Tensor]:
        gt = self._ground_truth_arrays()
        return {
            "gt_part_poses": torch.from_numpy(gt["poses"][None]),
            "gt_part_extents": torch.from_numpy(np.stack([self.asset.extents[n] for n in self.asset.part_names])[None]),
            "gt_joint_axes": torch.from_numpy(gt["axes"][None].copy()),
            "gt_joint_pivots": torch.from_numpy(gt["pivots"][None].copy()),
            "gt_joint_states": torch.from_numpy(gt["states"][None]),
            "target_index": torch.tensor([self.asset.part_names.index(self.target_part)]),
            "progress": torch.tensor([self.progress()]),
            "unstable": torch.tensor([self.unstable()]),
        }

    def unstable(self) -> bool:
        """The simulation blew up: a joint state not finite or past its limits (see
        :func:`tasks.placement.beyond_limits`). The episode then fails as ``sim_unstable``."""
        return beyond_limits(self.joint_states(), self._limits)

    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict[str, Any]) -> torch.Tensor:
        return info["progress"].to(torch.float32)

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict[str, Any]) -> torch.Tensor:
        return self.compute_dense_reward(obs, action, info) / self.success_amount
