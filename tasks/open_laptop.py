"""OpenLaptop-v1."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from mani_skill.utils.registration import register_env

from harness.contract import LAPTOP
from harness.contract.geometry import FloatArray
from tasks.base import ArticulatedTaskEnv, table_pose


@register_env(LAPTOP.task_id, max_episode_steps=200)
class OpenLaptopEnv(ArticulatedTaskEnv):
    """**Task description:** a Panda on a table raises a laptop's lid.

    **Randomisations** (all from the episode seed):

    - the laptop instance, from the chosen split (procedural: width, depth, base and lid
      thickness, lid depth, hinge inset and lift, upper limit, hinge friction and damping),
      unless a fixed ``instance`` or user ``asset`` is given;
    - laptop position: base centre at x in [-0.22, -0.14] m, y in [-0.1, 0.1] m; yaw facing the
      robot, jittered by up to 20 degrees;
    - the initial lid angle, uniform in [30, 70] degrees;
    - the camera looks at the laptop from behind-left-above (-0.45, 0.3, 0.55 m in the base
      frame), so the lid's outer face and the base are both in view; eye jitter of 5 cm per
      axis, look-at jitter of 3 cm; robot joints jitter 0.02 rad.

    **Success conditions:** the lid angle reaches at least ``success_angle_deg`` (default
    110 degrees).

    **Observations:** as in ``OpenDrawer-v1``, in every ManiSkill observation mode (default
    ``depth+segmentation``; see :mod:`tasks.sensing`); the part labels are ``base`` (0) and
    ``lid`` (1). ``info`` carries 2 parts and 1 joint, ``lid_angle`` (rad) and ``progress``,
    the lid's rotation since the start (rad).

    **Version history:** v1, first release.
    """

    category = LAPTOP
    CAMERA_EYE = (-0.45, 0.3, 0.55)

    def __init__(self, *args: Any, success_angle_deg: float = 110.0, **kwargs: Any) -> None:
        self.success_angle = float(np.deg2rad(success_angle_deg))
        super().__init__(*args, **kwargs)
        self.success_amount = self.success_angle

    def _sample_object_pose(self, rng: np.random.Generator) -> FloatArray:
        yaw = np.pi + rng.uniform(-np.deg2rad(20), np.deg2rad(20))
        return table_pose(
            rng.uniform(-0.22, -0.14),
            rng.uniform(-0.1, 0.1),
            yaw,
            float(self.asset.extents[self.asset.part_names[0]][2]),
        )

    def _sample_joint_states(self, rng: np.random.Generator) -> dict[str, float]:
        return {"lid": float(rng.uniform(np.deg2rad(30), np.deg2rad(70)))}

    def _sample_target(self, rng: np.random.Generator) -> str:
        return "lid"

    def evaluate(self) -> dict[str, torch.Tensor]:
        angle = float(self.joint_states()[self._joint_index["lid"]])
        return {
            "success": torch.tensor([angle >= self.success_angle]),
            "fail": torch.tensor([False]),
            "lid_angle": torch.tensor([angle]),
            **self._info_arrays(),
        }
