from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from harness.contract import TASKS
from harness.contract.geometry import make_pose, pose_from_wxyz
from policies.ik import PandaIk
from policies.panda_model import load_panda_model, tcp_pose
from tasks.base import PANDA_REST, ROBOT_BASE


def _random_arm(rng: np.random.Generator, n: int) -> np.ndarray:
    return PANDA_REST[:7] + rng.uniform(-0.5, 0.5, size=(n, 7))


@pytest.mark.sim
def test_kinematic_model_matches_the_simulated_panda() -> None:
    TASKS.get("OpenDrawer-v2")  # registers the task
    env = gym.make("OpenDrawer-v2", obs_mode="none")
    env.reset(seed=0)
    base: Any = env.unwrapped
    model = load_panda_model()
    world_from_base = make_pose(None, ROBOT_BASE)
    for q in _random_arm(np.random.default_rng(0), 10):
        base.agent.robot.set_qpos(torch.tensor(np.r_[q, 0.04, 0.04][None], dtype=torch.float32))
        sim = pose_from_wxyz(base.agent.tcp.pose.p[0].numpy(), base.agent.tcp.pose.q[0].numpy())
        ours = world_from_base @ tcp_pose(model, q)
        np.testing.assert_allclose(ours[:3, 3], sim[:3, 3], atol=1e-4)
        np.testing.assert_allclose(ours[:3, :3], sim[:3, :3], atol=1e-4)
    env.close()


@pytest.mark.unit
def test_ik_reaches_reachable_targets() -> None:
    model = load_panda_model()
    ik = PandaIk()
    rng = np.random.default_rng(1)
    for q in _random_arm(rng, 10):
        target = tcp_pose(model, q)
        result = ik.solve(PANDA_REST[:7], target)
        assert result.converged, result
        np.testing.assert_allclose(tcp_pose(model, result.qpos_arm)[:3, 3], target[:3, 3], atol=1.5e-3)
