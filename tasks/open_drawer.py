"""OpenDrawer-v2."""

from __future__ import annotations

from typing import Any

import numpy as np
from mani_skill.utils.registration import register_env

from harness.contract.geometry import FloatArray
from tasks.base import ArticulatedTaskEnv
from tasks.kits import DRAWER
from tasks.placement import table_pose
from tasks.viewpoints import CameraRig


@register_env(DRAWER.task_id, max_episode_steps=200)
class OpenDrawerEnv(ArticulatedTaskEnv):
    """**Task description:** a Panda on a table pulls one drawer of a cabinet open (1 to 4
    drawers; the classic procedural cabinets have three, the ``varied/...`` splits and imported
    cabinets any layout of ``docs/parts.md``).

    **Randomisations** (all from the episode seed):

    - the cabinet instance, from the chosen split (procedural: size, proportions, wall
      thickness, drawer heights, handle shape/length/thickness/standoff, travel, friction,
      damping), unless a fixed ``instance`` or user ``asset`` is given;
    - cabinet position: front face centre at x in [-0.10, 0.02] m, y in [-0.15, 0.15] m; yaw
      facing the robot, turned by up to 35 degrees either way; then shifted along the cabinet's
      own y so the target drawer stands where its centre was drawn (a no-op for centred drawers);
    - each drawer closed (probability 1/2) or open by up to 4 cm;
    - the target drawer, uniformly among the cabinet's drawers;
    - the camera is fixed to the robot's table (``viewpoint="rig"``, :mod:`tasks.viewpoints`):
      front-left-above the cabinets at (-0.64, -0.45, 0.8) m in the world (robot) frame,
      looking at (0.16, 0.0, 0.3) m, eye and look-at jitter of 3 cm per axis; robot joints
      jitter 0.02 rad.

    **Success conditions:** the target drawer is pulled out by at least ``success_distance``
    (default 0.15 m) beyond its initial state, while no other drawer moved more than
    ``other_tolerance`` (default 0.02 m).

    **Observations** (``obs_mode="depth+segmentation"``, the default): ``sensor_data
    .depth_camera.depth`` float32 metres (320x240, ``depth_noise`` applied), ``.segmentation``
    the part index per pixel (-1 off the object; parts ``body``, ``drawer_0``, ... in the order of
    ``docs/parts.md``), ``sensor_param`` with OpenCV intrinsics and extrinsics, ``agent`` (qpos, qvel)
    and ``extra.tcp_pose``. The other ManiSkill modes work too (see :mod:`tasks.sensing`):
    ``none``, ``state`` (flat (25,) vector), ``state_dict``, ``rgbd`` (``rgb`` uint8 and
    ``depth``), ``rgb``, ``depth``, ``segmentation`` and ``pointcloud`` (world-frame ``xyzw``,
    ``rgb`` and part-label ``segmentation`` per pixel; no depth noise). The harness uses
    ``none`` and asks the task for the estimator's view (``observe()``), the robot state
    (``robot_state()``) and the goal (``goal``). ``info`` carries the ground-truth articulation
    (the cabinet's parts and joints; world frame), the target part index, ``other_motion`` (largest
    displacement of another drawer, m), ``progress`` (target displacement, m) and ``unstable``
    (a joint state not finite or past its limits: a physics blow-up, which ends the episode
    as failed, ``fail``, and never counts as success).

    **Version history:** v2, the camera is fixed to the robot's table and the cabinet turns by up
    to 35 degrees (v1: the camera rode with the cabinet, which turned by up to 20 degrees, so the
    cabinet's rotation in the camera frame hardly varied).
    """

    category = DRAWER
    CAMERA_RIG = CameraRig(eye=(-0.6, -0.3, 0.95), target=(0.16, 0.0, 0.3))
    MAX_YAW_DEG = 35.0

    def __init__(
        self, *args: Any, success_distance: float = DRAWER.success_amount, other_tolerance: float = 0.02, **kwargs: Any
    ) -> None:
        self.success_amount = success_distance
        self.other_tolerance = other_tolerance
        super().__init__(*args, **kwargs)

    def _sample_object_pose(self, rng: np.random.Generator) -> FloatArray:
        yaw = np.pi + rng.uniform(-np.deg2rad(self.MAX_YAW_DEG), np.deg2rad(self.MAX_YAW_DEG))
        front = np.array([rng.uniform(-0.10, 0.02), rng.uniform(-0.15, 0.15)])
        half_depth = float(self.asset.extents[self.asset.part_names[0]][0])
        centre = front - half_depth * np.array([np.cos(yaw), np.sin(yaw)])
        return table_pose(centre[0], centre[1], yaw, float(self.asset.extents[self.asset.part_names[0]][2]))

    def _sample_joint_states(self, rng: np.random.Generator) -> dict[str, float]:
        return {p: (0.0 if rng.random() < 0.5 else float(rng.uniform(0.0, 0.04))) for p in self.asset.part_names[1:]}

    def _sample_target(self, rng: np.random.Generator) -> str:
        return str(self.asset.part_names[1 + int(rng.integers(len(self.asset.part_names) - 1))])

    def success_options(self) -> dict[str, float]:
        return {"other_tolerance": self.other_tolerance}
