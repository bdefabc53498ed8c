"""apeloop tasks: procedural articulated assets and the OpenDrawer / OpenLaptop environments.

Importing the package is cheap (neither ManiSkill nor torch) and registers nothing: the
environment classes load on first use (``tasks.OpenDrawerEnv``, ``import tasks.open_drawer``),
and loading a task module registers its environment with ManiSkill and Gymnasium;
``import tasks.envs`` registers them all. The harness reaches them by name through
:data:`harness.contract.TASKS` (entry points ``apeloop.tasks``), which imports them the same way.

Public names:

- :data:`TASK_IDS`: the ids of the tasks apeloop ships, one per built-in category.
- :class:`ArticulatedTaskEnv` (:mod:`tasks.base`), :class:`OpenDrawerEnv`,
  :class:`OpenLaptopEnv`: the environments; :class:`Capture` (:mod:`tasks.sensing`): one
  rendered depth frame.
- :class:`TaskError`: the root of every error the package raises on purpose.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from tasks.errors import TaskError
from tasks.kits import DOOR, DRAWER, LAPTOP

if TYPE_CHECKING:
    from tasks.base import ArticulatedTaskEnv
    from tasks.open_door import OpenDoorEnv
    from tasks.open_drawer import OpenDrawerEnv
    from tasks.open_laptop import OpenLaptopEnv
    from tasks.sensing import Capture

TASK_IDS: tuple[str, ...] = (DRAWER.task_id, LAPTOP.task_id, DOOR.task_id)
"""Ids of apeloop's own tasks (``OpenDrawer-v2``, ``OpenLaptop-v2``, ``OpenDoor-v1``), from their categories."""

_LAZY = {
    "ArticulatedTaskEnv": "tasks.base",
    "Capture": "tasks.sensing",
    "OpenDoorEnv": "tasks.open_door",
    "OpenDrawerEnv": "tasks.open_drawer",
    "OpenLaptopEnv": "tasks.open_laptop",
}

__all__ = ["TASK_IDS", "ArticulatedTaskEnv", "Capture", "OpenDoorEnv", "OpenDrawerEnv", "OpenLaptopEnv", "TaskError"]


def __getattr__(name: str) -> Any:
    """Import an environment class on first access (PEP 562)."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tasks' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
