"""The data contract every apeloop package speaks: numpy and scipy only, no import of any other
apeloop package. See :mod:`harness.contract.types` for the frames and units."""

from harness.contract.categories import VIEWPOINTS, CategorySpec
from harness.contract.errors import ApeloopError, ContractError
from harness.contract.estimator import Estimator, EstimatorError
from harness.contract.policy import Outcome, Policy, PolicyError
from harness.contract.registry import (
    CATEGORIES,
    COMMANDS,
    ESTIMATORS,
    POLICIES,
    TASKS,
    Registry,
    RegistryError,
    parse_spec,
)
from harness.contract.task import STEP_KEYS, StepResult, Task, check_task
from harness.contract.types import (
    JOINT_TYPES,
    ArticulationEstimate,
    Goal,
    Joint,
    JointType,
    Observation,
    Part,
    RobotState,
)

__all__ = [
    "CATEGORIES",
    "COMMANDS",
    "ESTIMATORS",
    "JOINT_TYPES",
    "POLICIES",
    "STEP_KEYS",
    "TASKS",
    "VIEWPOINTS",
    "ApeloopError",
    "ArticulationEstimate",
    "CategorySpec",
    "ContractError",
    "Estimator",
    "EstimatorError",
    "Goal",
    "Joint",
    "JointType",
    "Observation",
    "Outcome",
    "Part",
    "Policy",
    "PolicyError",
    "Registry",
    "RegistryError",
    "RobotState",
    "StepResult",
    "Task",
    "check_task",
    "parse_spec",
]
