"""Importing this module registers every apeloop task with ManiSkill and Gymnasium (as
``import mani_skill.envs`` does for ManiSkill's own tasks)::

    import gymnasium as gym
    import tasks.envs  # noqa: F401

    env = gym.make("OpenDrawer-v2", obs_mode="rgbd")
"""

from __future__ import annotations

from tasks.open_door import OpenDoorEnv
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv

__all__ = ["OpenDoorEnv", "OpenDrawerEnv", "OpenLaptopEnv"]
