"""OpenLaptop-v2."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from mani_skill.utils.registration import register_env

from harness.contract.geometry import FloatArray
from tasks.assets.collection import load_user_assets
from tasks.base import ArticulatedTaskEnv
from tasks.errors import TaskError
from tasks.kits import LAPTOP
from tasks.placement import table_pose
from tasks.viewpoints import CameraRig

DEFAULT_SHARE = 0.9
"""The share of a hinge's range that counts as opened when the hinge stops before the success angle."""
MIN_SUCCESS_DEG = 80.0
"""The least success angle an object may have: the lid starts at up to 70 degrees."""


def success_angle(angle: float, share: float, travel: float) -> float:
    """The success angle (rad) of a lid whose hinge opens ``travel`` rad from closed: the task's
    ``angle`` where the hinge reaches it, else ``share`` of the hinge's range."""
    return angle if travel >= angle - 1e-9 else share * float(travel)


def accepted_travel(angle: float, share: float) -> float:
    """The least hinge range (rad) whose success angle (:func:`success_angle`) is at least
    :data:`MIN_SUCCESS_DEG`."""
    return min(angle, float(np.deg2rad(MIN_SUCCESS_DEG)) / share)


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

    **Success conditions:** the lid angle reaches at least the object's success angle:
    ``success_angle_deg`` (default 110 degrees), or, for a hinge that stops before it,
    ``success_share`` (default 0.9) of the hinge's range. Every episode records the angle it
    used (``success_amount``, rad). An object whose success angle would be under
    :data:`MIN_SUCCESS_DEG` (the lid starts at up to 70 degrees) is refused.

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

    def __init__(
        self, *args: Any, success_angle_deg: float = 110.0, success_share: float = DEFAULT_SHARE, **kwargs: Any
    ) -> None:
        if not 0.0 < success_share <= 1.0:
            raise TaskError(f"success_share must be in (0, 1], got {success_share!r}")
        self.success_angle = float(np.deg2rad(success_angle_deg))
        self.success_share = float(success_share)
        self.success_amount = self.success_angle  # each object's own from _load_scene on
        super().__init__(*args, **kwargs)

    @classmethod
    def check_asset(cls, path: str | os.PathLike[str]) -> None:
        load_user_assets(path, cls.category, accepted_travel(LAPTOP.success_amount, DEFAULT_SHARE))

    def required_travel(self) -> float:
        return accepted_travel(self.success_angle, self.success_share)

    def _load_scene(self, options: dict[str, Any]) -> None:
        super()._load_scene(options)
        self.success_amount = success_angle(
            self.success_angle, self.success_share, self._limits[self._joint_index["lid"], 1]
        )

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
