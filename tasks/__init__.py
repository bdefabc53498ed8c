"""apeloop tasks: procedural articulated assets and the OpenDrawer / OpenLaptop environments.

Importing this package registers ``OpenDrawer-v1`` and ``OpenLaptop-v1`` with ManiSkill (and so
with Gymnasium).
"""

from tasks.base import ArticulatedTaskEnv, Capture, TaskError
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv

TASK_IDS: tuple[str, ...] = ("OpenDrawer-v1", "OpenLaptop-v1")

__all__ = ["TASK_IDS", "ArticulatedTaskEnv", "Capture", "OpenDrawerEnv", "OpenLaptopEnv", "TaskError"]
