"""What an episode records, on a task without a simulator: a failure class is never a success,
whatever the task's own ``info`` says, and ground truth goes only to apeloop's own oracles, not to
a plugin that subclasses one."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from harness.contract import ESTIMATORS, ArticulationEstimate, Goal, Outcome, Policy, PolicyError
from harness.estimators.oracle import OracleEstimator
from harness.eval.config import EvalConfig
from harness.eval.episode import run_episode
from harness.eval.factory import is_privileged, open_estimator
from harness.eval.isolation import IsolatedEstimator
from harness.eval.summary import summarize_run
from tests.harness.eval.test_isolation import _FakeTask

pytestmark = pytest.mark.unit
CONFIG = EvalConfig("OpenDrawer-v2", "oracle")


class _Task(_FakeTask):
    """A drawer task whose ``info`` always says success (the policy's classification decides)."""

    def robot_state(self) -> Any:
        from harness.contract import RobotState

        return RobotState(np.zeros(9), np.zeros(3), np.eye(4))

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        return None, 0.0, False, False, self.evaluate()

    def evaluate(self) -> dict[str, Any]:
        return {"success": np.array([True]), "progress": np.array([0.2]), "unstable": np.array([False])}


class _Policy(Policy):
    """Acts once, then classifies the episode as ``failure`` (or raises it at ``start``)."""

    failure_classes = ("no_ik_solution", "collision")

    def __init__(self, failure: str, at_start: bool = False) -> None:
        self.failure, self.at_start, self.acted = failure, at_start, False

    def start(self, estimate: ArticulationEstimate, goal: Goal, robot: Any) -> dict[str, Any]:
        if self.at_start:
            raise PolicyError("cannot plan", failure=self.failure)
        return {}

    def act(self, robot: Any) -> Any:
        if self.acted:
            return None
        self.acted = True
        return np.zeros(8, dtype=np.float32)

    def outcome(self, success: bool, progress: Sequence[float]) -> Outcome:
        return Outcome(self.failure)


@pytest.mark.parametrize("at_start", [True, False])
def test_a_failure_class_is_never_a_success(at_start: bool) -> None:
    task = _Task()
    record = run_episode(task, OracleEstimator(), _Policy("collision", at_start), 3, CONFIG)  # type: ignore[arg-type]
    assert record.failure == "collision" and record.success is False
    assert record.progress == pytest.approx(0.2)
    summary = summarize_run([record], CONFIG, {})
    assert summary.successes == 0 and summary.failures == {"collision": 1}


def test_a_success_without_a_failure_class_is_one() -> None:
    class Fine(_Policy):
        def outcome(self, success: bool, progress: Sequence[float]) -> Outcome:
            return Outcome(None)

    record = run_episode(_Task(), OracleEstimator(), Fine("collision"), 3, CONFIG)  # type: ignore[arg-type]
    assert record.success is True and record.failure is None


class OracleSubclass(OracleEstimator):
    """A plugin's estimator that subclasses apeloop's oracle, hoping to inherit its privilege."""


def test_a_subclass_of_the_oracle_runs_isolated_and_never_sees_ground_truth() -> None:
    assert not is_privileged(OracleSubclass())
    with ESTIMATORS.registered("test-oracle-subclass", OracleSubclass):
        est = open_estimator("test-oracle-subclass", timeout=20.0)
        try:
            assert isinstance(est, IsolatedEstimator)  # in its own process, like any plugin
            assert not is_privileged(est)
            record = run_episode(_Task(), est, _Policy("collision"), 3, CONFIG)  # type: ignore[arg-type]
        finally:
            est.close()
    assert record.failure == "estimator_failure" and record.success is False
    assert "no ground truth" in (record.error or "")
