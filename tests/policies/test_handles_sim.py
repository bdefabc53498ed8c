"""The policy finds the handle in a rendered episode's observation, whatever the estimate's
error across the drawer's face; without the observation it grasps where the box says."""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import tasks.envs  # noqa: F401  (registers the tasks)
from harness.contract import ArticulationEstimate, Part
from harness.contract.geometry import make_pose
from policies.grasp_pull import GraspPullPolicy
from tasks.kits import DRAWER

pytestmark = pytest.mark.sim


def _shifted(gt: ArticulationEstimate, part: str, offset: np.ndarray) -> ArticulationEstimate:
    """``gt`` with ``part``'s box moved by ``offset`` in its own frame."""
    parts = tuple(
        dataclasses.replace(p, pose=p.pose @ make_pose(None, offset)) if p.name == part else p for p in gt.parts
    )
    return ArticulationEstimate(gt.category, parts, gt.joints)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_box_four_centimetres_off_still_grasps_the_handle(seed: int) -> None:
    env = gym.make(DRAWER.task_id, obs_mode="none")
    try:
        env.reset(seed=seed)
        task: Any = env.unwrapped
        gt, target = task.ground_truth(), task.target_part
        part: Part = gt.part(target)
        n = part.pose[:3, 0]
        truth = part.pose[:3, 3] + n * part.extents[0] - n * GraspPullPolicy().config.handle_depth
        off = _shifted(gt, target, np.array([0.0, 0.04, -0.02]))
        blind = GraspPullPolicy(look_for_handle=False).start(off, task.goal, task.robot_state())
        assert np.linalg.norm(np.array(blind["grasp_point"]) - truth) > 0.04
        policy = GraspPullPolicy()
        policy.observe(task.observe(task.capture()))
        plan = policy.start(off, task.goal, task.robot_state())
        assert plan["handle"]["seen"] and plan["handle"]["points"] > 50
        # the procedural handle is centred on the box's front face: the truth's grasp point
        assert np.linalg.norm(np.array(plan["grasp_point"]) - truth) < 0.012
    finally:
        env.close()
