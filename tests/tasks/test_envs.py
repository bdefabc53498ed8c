"""The two tasks themselves (tasks.open_drawer, tasks.open_laptop): registration, success
conditions and the lid's friction."""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from mani_skill.utils.registration import REGISTERED_ENVS

import tasks
from harness.contract import TASKS
from tasks.kits import DOOR, DRAWER, LAPTOP
from tasks.open_door import OpenDoorEnv
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv

pytestmark = pytest.mark.sim


def test_tasks_are_registered_under_their_categories_ids() -> None:
    assert (
        tasks.TASK_IDS
        == (DRAWER.task_id, LAPTOP.task_id, DOOR.task_id)
        == ("OpenDrawer-v2", "OpenLaptop-v2", "OpenDoor-v1")
    )
    for cls, category in ((OpenDrawerEnv, DRAWER), (OpenLaptopEnv, LAPTOP), (OpenDoorEnv, DOOR)):
        assert cls.category is category
        assert TASKS.get(category.task_id) is cls
        assert REGISTERED_ENVS[category.task_id].cls is cls
        assert gym.spec(category.task_id).max_episode_steps == 200
    assert tasks.OpenDrawerEnv is OpenDrawerEnv and "OpenLaptopEnv" in dir(tasks)


@pytest.mark.parametrize(("module", "registered"), [("tasks", False), ("tasks.envs", True)])
def test_only_the_task_modules_register(module: str, registered: bool) -> None:
    code = f"import gymnasium, {module}; print([t in gymnasium.registry for t in {list(tasks.TASK_IDS)}])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == str([registered] * len(tasks.TASK_IDS))


def test_drawer_success_needs_the_target_only() -> None:
    env = gym.make("OpenDrawer-v2", obs_mode="none", success_distance=0.15)
    env.reset(seed=4)
    base: Any = env.unwrapped
    assert base.success_amount == DRAWER.success_amount
    i = base._joint_index[base.target_part]
    q = base.object.get_qpos().clone()
    q[0, i] += 0.16
    base.object.set_qpos(q)
    assert bool(base.evaluate()["success"][0])
    q[0, (i + 1) % 3] += 0.05
    base.object.set_qpos(q)
    assert not bool(base.evaluate()["success"][0])
    env.close()


def test_laptop_success_and_lid_is_held_by_friction() -> None:
    env = gym.make("OpenLaptop-v2", obs_mode="none")
    for seed in range(3):
        env.reset(seed=seed)
        base: Any = env.unwrapped
        start = base.joint_states()[0]
        hold = base.agent.robot.get_qpos()[0, :8].cpu().numpy()
        for _ in range(40):  # 2 s, the robot holding still away from the lid
            env.step(hold)
        assert abs(base.joint_states()[0] - start) < np.deg2rad(3)
        assert not bool(base.evaluate()["success"][0])
        base.object.set_qpos(torch.tensor([[np.deg2rad(112.0)]]))
        assert bool(base.evaluate()["success"][0])
    env.close()
