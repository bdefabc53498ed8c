"""The task boundary: what the episode loop may call on a task (``env.unwrapped`` of a Gymnasium
environment registered in :data:`~harness.contract.registry.TASKS`), and what one step reports.

apeloop's tasks (``tasks/``) implement :class:`Task`; a plugin task implements the same members
and reports :data:`STEP_KEYS` in the ``info`` of every ``step`` and of ``evaluate``, each batched
over the one environment as ManiSkill does (``info["success"][0]``) or a plain value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, Protocol, cast, runtime_checkable

import numpy as np

from harness.contract.errors import ContractError
from harness.contract.types import ArticulationEstimate, Goal, Observation, RobotState

STEP_KEYS = ("success", "progress")
"""What every step's ``info`` must hold; ``unstable`` (a physics blow-up) is optional."""


@runtime_checkable
class Task(Protocol):
    """What the episode loop reaches of a task, and nothing else (it resets and steps the
    Gymnasium environment that wraps it).

    Attributes:
        instance_id: The object of this episode (a procedural instance or a user object's name).
        target_part: The part the goal is about.
        goal: What counts as success (:class:`~harness.contract.types.Goal`).
    """

    instance_id: str
    target_part: str
    goal: Goal

    def capture(self) -> Any:
        """Render the camera once; the capture is handed back to :meth:`observe` and
        :meth:`visible_ratio` and carries ``extrinsics`` (world to camera, 4x4)."""
        ...

    def ground_truth(self) -> ArticulationEstimate:
        """Every part and joint of this episode's object, world frame (for the metrics, and
        apeloop's own oracles)."""
        ...

    def visible_ratio(self, capture: Any) -> Mapping[str, float]:
        """Per part, the share of its pixels the camera sees."""
        ...

    def observe(self, capture: Any, n_points: int) -> Observation:
        """The estimator's input; :class:`~harness.contract.errors.ContractError` for an
        observation that is no observation (an empty or non-finite depth image)."""
        ...

    def robot_state(self) -> RobotState: ...

    def evaluate(self) -> Mapping[str, Any]:
        """The :data:`STEP_KEYS` of the current state."""
        ...


_MEMBERS = ("instance_id", "target_part", "goal", "capture", "ground_truth", "visible_ratio", "observe",
            "robot_state", "evaluate")  # fmt: skip


def check_task(task: object) -> Task:
    """``task`` as a :class:`Task`, or a :class:`ContractError` naming the members it lacks."""
    missing = [name for name in _MEMBERS if not hasattr(task, name)]
    if missing:
        raise ContractError(f"task {type(task).__name__} lacks {', '.join(missing)} of the Task protocol")
    return cast(Task, task)  # what isinstance(task, Task) would check again


def _first(value: Any) -> Any:
    """A value batched over one environment (a tensor or array of shape (1,)), or a plain one."""
    arr = np.asarray(value.cpu() if hasattr(value, "cpu") else value)
    return arr.reshape(-1)[0] if arr.ndim else arr[()]


@dataclasses.dataclass(frozen=True)
class StepResult:
    """What a task says of its state after a step.

    Attributes:
        success: The goal is met.
        progress: How far the target part has moved towards it, from the episode's start
            (the task's own unit: metres of travel, radians of rotation).
        unstable: The physics blew up (never a success, whatever ``success`` says).
    """

    success: bool
    progress: float
    unstable: bool = False

    @classmethod
    def from_info(cls, info: Mapping[str, Any]) -> StepResult:
        """Read a task's ``info``; :class:`ContractError` naming a key it lacks."""
        missing = [k for k in STEP_KEYS if k not in info]
        if missing:
            raise ContractError(f"the task's info lacks {', '.join(missing)} (it has {', '.join(sorted(info))})")
        unstable = "unstable" in info and bool(_first(info["unstable"]))
        return cls(bool(_first(info["success"])), float(_first(info["progress"])), unstable)
