"""OpenLaptop-v2."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from mani_skill.utils.registration import register_env

from harness.contract import LAPTOP
from harness.contract.geometry import FloatArray
from tasks.base import ArticulatedTaskEnv
from tasks.placement import table_pose
from tasks.viewpoints import CameraRig


@register_env(LAPTOP.task_id, max_episode_steps=200)
class OpenLaptopEnv(ArticulatedTaskEnv):
    """**Task description:** a Panda on a table raises a laptop's lid.

    **Randomisations** (all from the episode seed):

    - the laptop instance, from the chosen split (procedural: width, depth, base and lid
      thickness, lid depth, hinge inset and lift, upper limit, hinge friction and damping),
      unless a fixed ``instance`` or user ``asset`` is given;
    - laptop position: base centre at x in [-0.24, -0.12] m, y in [-0.15, 0.15] m; yaw facing
      the robot, turned by up to 35 degrees either way;
    - the initial lid angle, uniform in [30, 70] degrees;
    - the camera is fixed to the robot's table (``viewpoint="rig"``, :mod:`tasks.viewpoints`):
      beyond the laptop, to its right as the robot sees it, at (0.27, -0.3, 0.56) m in the world
      (robot) frame, looking back at (-0.18, 0.0, 0.02) m, so the lid's outer face and the base
      are both in view; eye and look-at jitter of 3 cm per axis; robot joints jitter 0.02 rad.

    **Success conditions:** the lid angle reaches at least ``success_angle_deg`` (default
    110 degrees).

    **Observations:** as in ``OpenDrawer-v2``, in every ManiSkill observation mode (default
    ``depth+segmentation``; see :mod:`tasks.sensing`); the part labels are ``base`` (0) and
    ``lid`` (1). ``info`` carries 2 parts and 1 joint, ``lid_angle`` (rad) and ``progress``,
    the lid's rotation since the start (rad), and ``unstable`` (as in ``OpenDrawer-v2``: a blow-up
    fails the episode).

    **Version history:** v2, the camera is fixed to the robot's table and the laptop turns by up
    to 35 degrees (v1: the camera rode with the laptop, which turned by up to 20 degrees).
    """

    category = LAPTOP
    CAMERA_RIG = CameraRig(eye=(0.02, -0.55, 0.62), target=(-0.18, 0.0, 0.03))
    MAX_YAW_DEG = 35.0

    def __init__(self, *args: Any, success_angle_deg: float = 110.0, **kwargs: Any) -> None:
        self.success_angle = float(np.deg2rad(success_angle_deg))
        super().__init__(*args, **kwargs)
        self.success_amount = self.success_angle

    def _sample_object_pose(self, rng: np.random.Generator) -> FloatArray:
        yaw = np.pi + rng.uniform(-np.deg2rad(self.MAX_YAW_DEG), np.deg2rad(self.MAX_YAW_DEG))
        return table_pose(
            rng.uniform(-0.24, -0.12),
            rng.uniform(-0.15, 0.15),
            yaw,
            float(self.asset.extents[self.asset.part_names[0]][2]),
        )

    def _sample_joint_states(self, rng: np.random.Generator) -> dict[str, float]:
        return {"lid": float(rng.uniform(np.deg2rad(30), np.deg2rad(70)))}

    def _sample_target(self, rng: np.random.Generator) -> str:
        return "lid"

    def evaluate(self) -> dict[str, torch.Tensor]:
        angle = float(self.joint_states()[self._joint_index["lid"]])
        info = self._info_arrays()
        unstable = bool(info["unstable"][0])  # a blow-up is never a success
        return {
            "success": torch.tensor([angle >= self.success_angle and not unstable]),
            "fail": torch.tensor([unstable]),
            "lid_angle": torch.tensor([angle]),
            **info,
        }
