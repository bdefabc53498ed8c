"""The policy protocol: an estimate in, actions out, and the policy's own failure classes.

The episode calls, in order: :meth:`Policy.observe` with the estimator's observation;
:meth:`Policy.start` once with the estimate (world frame), the goal and the robot's state;
:meth:`Policy.act` before every control step until it returns ``None`` or the episode ends
(then :meth:`Policy.stop`); :meth:`Policy.outcome` once to classify the episode. A policy sees
only the observation, the estimate, the goal and the robot, never ground truth, so every
estimator meets the same policy.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from harness.contract.errors import ApeloopError
from harness.contract.types import ArticulationEstimate, Goal, Observation, RobotState


class PolicyError(ApeloopError, RuntimeError):
    """The policy cannot plan for this input.

    Attributes:
        failure: The failure class the episode records (one of the policy's
            ``failure_classes``).
    """

    def __init__(self, message: str, failure: str) -> None:
        super().__init__(message)
        self.failure = failure


@dataclasses.dataclass(frozen=True)
class Outcome:
    """How an episode ended, as the policy classifies it.

    Attributes:
        failure: A failure class of the policy, or ``None`` for a success.
        diagnostics: JSON-able values the episode record keeps beside it.
    """

    failure: str | None
    diagnostics: Mapping[str, Any] = dataclasses.field(default_factory=dict)


class Policy(abc.ABC):
    """Base class of every policy. One instance serves many episodes, one at a time."""

    failure_classes: ClassVar[tuple[str, ...]] = ()
    """Every failure class :meth:`outcome` (or a :class:`PolicyError`) may report."""
    control_mode: ClassVar[str] = "pd_joint_pos"
    """The ManiSkill controller the actions are meant for."""

    def observe(self, observation: Observation) -> None:  # noqa: B027  (optional hook)
        """The estimator's observation of this episode (depth, mask, camera; never ground
        truth), given just before :meth:`start`: a policy that looks for the handle itself
        reads it here. The default ignores it."""

    @abc.abstractmethod
    def start(self, estimate: ArticulationEstimate, goal: Goal, robot: RobotState) -> dict[str, Any]:
        """Plan an episode; returns the plan's JSON-able description for the record.

        Raises:
            PolicyError: no plan for this estimate (its ``failure`` is recorded).
        """

    @abc.abstractmethod
    def act(self, robot: RobotState) -> NDArray[np.float32] | None:
        """The next action, given the robot's state after the last step; ``None`` when done."""

    def stop(self, robot: RobotState) -> None:  # noqa: B027  (optional hook)
        """The episode ended (success or time limit) before the policy was done."""

    @abc.abstractmethod
    def outcome(self, success: bool, progress: Sequence[float]) -> Outcome:
        """Classify the episode from the task's verdict and the target's progress per step."""
