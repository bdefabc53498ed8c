"""What an episode records, on a task without a simulator: a failure class is never a success,
whatever the task's own ``info`` says, and ground truth goes only to apeloop's own oracles, not to
a plugin that subclasses one."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from harness.contract import ESTIMATORS, ArticulationEstimate, Goal, Observation, Outcome, Policy, PolicyError
from harness.estimators.oracle import OracleEstimator
from harness.eval.config import EvalConfig
from harness.eval.episode import run_episode
from harness.eval.factory import is_privileged, open_estimator
from harness.eval.isolation import IsolatedEstimator
from harness.eval.records import EpisodeRecord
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


class _ScriptedTask(_Task):
    """A task that records what the episode loop hands it and reports a scripted progress per
    step; ``unstable_at`` / ``truncate_at``: the step (1-based) that blows up or runs out."""

    def __init__(self, unstable_at: int = 0, truncate_at: int = 0, success_at: int = 0, terminate_at: int = 0) -> None:
        super().__init__()
        self.unstable_at, self.truncate_at, self.success_at = unstable_at, truncate_at, success_at
        self.terminate_at = terminate_at
        self.calls: list[tuple[str, Any]] = []
        self.n = 0

    def reset(self, seed: int) -> None:
        self.calls.append(("reset", seed))
        self.n = 0
        super().reset(seed)

    def capture(self) -> Any:
        self.cap = super().capture()
        return self.cap

    def visible_ratio(self, cap: Any) -> dict[str, float]:
        self.calls.append(("visible_ratio", cap is self.cap))
        return {"drawer_0": 0.75}

    def observe(self, cap: Any, n_points: int) -> Observation:
        self.calls.append(("observe", (cap is self.cap, n_points)))
        return super().observe(cap, n_points)

    def robot_state(self) -> Any:
        from harness.contract import RobotState

        return RobotState(np.zeros(9), np.array([0.1 * self.n, 0.0, 0.5]), np.eye(4))

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self.n += 1
        self.calls.append(("step", np.asarray(action).tolist()))
        return None, 0.0, self.n == self.terminate_at, self.n == self.truncate_at, self.evaluate()

    def evaluate(self) -> dict[str, Any]:
        return {
            "success": np.array([bool(self.success_at) and self.n >= self.success_at]),
            "progress": np.array([0.01 * self.n]),
            "unstable": np.array([self.n == self.unstable_at]),
        }


class _Recorder(Policy):
    """Acts ``steps`` times with action [k, ...], records what it is given."""

    failure_classes = ("timeout",)

    def __init__(self, steps: int = 4) -> None:
        self.steps, self.k, self.stops = steps, 0, 0
        self.seen: dict[str, Any] = {}

    def observe(self, observation: Observation) -> None:
        self.seen["observation"] = observation

    def start(self, estimate: ArticulationEstimate, goal: Goal, robot: Any) -> dict[str, Any]:
        self.seen.update(estimate=estimate, goal=goal, robot=robot)
        return {"strategy": "test", "waypoints": [[1.0, 2.0]]}

    def act(self, robot: Any) -> Any:
        self.seen.setdefault("act_robots", []).append(robot)
        self.k += 1
        return None if self.k > self.steps else np.full(8, float(self.k), dtype=np.float32)

    def stop(self, robot: Any) -> None:
        self.seen["stop_robot"] = robot
        self.stops += 1

    def outcome(self, success: bool, progress: Sequence[float]) -> Outcome:
        return Outcome(None if success else "timeout", {"seen_progress": list(progress)})


def test_the_record_holds_what_the_loop_handed_and_measured() -> None:
    task, policy = _ScriptedTask(), _Recorder(steps=4)
    config = EvalConfig("OpenDrawer-v2", "oracle", n_points=512)
    record = run_episode(task, OracleEstimator(), policy, 7, config)  # type: ignore[arg-type]
    gt = task.ground_truth()
    # what the task was asked: the seed, the capture it gave for the points and visibility
    assert task.calls[0] == ("reset", 7)
    assert ("visible_ratio", True) in task.calls and ("observe", (True, 512)) in task.calls
    # what the policy was given: the observation, the estimate in the world frame (the oracle's:
    # the ground truth), the task's goal and the robot
    assert policy.seen["observation"] is task.obs and policy.seen["goal"] is task.goal
    np.testing.assert_allclose(policy.seen["estimate"].part("drawer_0").pose, gt.part("drawer_0").pose, atol=1e-9)
    assert policy.seen["robot"] is not None
    # the policy acts on the robot's state after each step (the first before any)
    assert [r.tcp[0] for r in policy.seen["act_robots"]] == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    # every action went to the simulator in order, and the loop stopped when the policy did
    assert [c[1][0] for c in task.calls if c[0] == "step"] == [1.0, 2.0, 3.0, 4.0]
    assert record.steps == 4 and policy.stops == 0
    assert record.trace == {
        "tcp": [[0.1 * k, 0.0, 0.5] for k in range(1, 5)],
        "progress": [0.01 * k for k in range(1, 5)],
    }
    assert record.diagnostics["seen_progress"] == [0.01 * k for k in range(1, 5)]
    assert record.failure == "timeout" and record.error is None and record.success is False
    assert record.plan == {"strategy": "test", "waypoints": [[1.0, 2.0]]}
    assert record.visible_ratio == {"drawer_0": 0.75} and record.instance == task.instance_id
    assert record.target_part == "drawer_0" and record.success_amount == pytest.approx(0.15)
    assert record.progress == pytest.approx(0.04) and record.seed == 7
    np.testing.assert_array_equal(record.camera_extrinsics, task.obs.extrinsics)
    assert record.camera_extrinsics is not None and record.camera_extrinsics.dtype == np.float64
    assert record.estimate is not None and record.errors is not None and record.ground_truth is not None
    assert record.errors.parts["drawer_0"].rotation_error_deg == pytest.approx(0.0, abs=1e-6)
    assert record.errors.parts["drawer_0"].front_error_m == pytest.approx(0.0, abs=1e-9)
    # the timings: each phase its own, none negative, the episode at least their sum
    t = record.timing
    assert set(t) == {"estimate_s", "policy_s", "sim_s", "episode_s"}
    assert all(0.0 <= v < 5.0 for v in t.values())
    assert t["episode_s"] >= t["estimate_s"] + t["policy_s"] + t["sim_s"] - 1e-9


def test_the_loop_ends_at_success_a_blow_up_or_the_time_limit_and_stops_the_policy() -> None:
    for task, failure, steps in (
        (_ScriptedTask(success_at=2), None, 2),
        (_ScriptedTask(unstable_at=3, success_at=3), "sim_unstable", 3),  # a blow-up is never a success
        (_ScriptedTask(truncate_at=2), "timeout", 2),
        (_ScriptedTask(terminate_at=3), "timeout", 3),
    ):
        policy = _Recorder(steps=10)
        record = run_episode(task, OracleEstimator(), policy, 1, CONFIG)  # type: ignore[arg-type]
        assert (record.failure, record.steps, policy.stops) == (failure, steps, 1)
        assert record.success is (failure is None)
        assert policy.seen["stop_robot"].tcp[0] == pytest.approx(0.1 * steps)  # stopped where it was
    # a policy with nothing to do: the task neither succeeded nor blew up, and nothing was stepped
    policy = _Recorder(steps=0)
    record = run_episode(_ScriptedTask(), OracleEstimator(), policy, 1, CONFIG)  # type: ignore[arg-type]
    assert (record.failure, record.steps, record.diagnostics["seen_progress"]) == ("timeout", 0, [])


class _Saying(Policy):
    failure_classes = ("no_ik_solution",)

    def start(self, estimate: ArticulationEstimate, goal: Goal, robot: Any) -> dict[str, Any]:
        raise PolicyError("no approach solves: tried 4 tilts", failure="no_ik_solution")

    def act(self, robot: Any) -> Any:
        return None

    def outcome(self, success: bool, progress: Sequence[float]) -> Outcome:
        return Outcome(None)


def test_each_early_end_is_recorded_with_its_class_and_message() -> None:
    from harness.contract import ContractError

    record = run_episode(_ScriptedTask(), OracleEstimator(), _Saying(), 1, CONFIG)  # type: ignore[arg-type]
    assert (record.failure, record.error) == ("no_ik_solution", "no approach solves: tried 4 tilts")
    assert record.estimate is not None and record.steps is None
    assert set(record.timing) == {"estimate_s", "policy_s", "sim_s", "episode_s"} and record.timing["sim_s"] == 0.0
    assert 0.0 <= record.timing["policy_s"] < 1.0 and 0.0 <= record.timing["estimate_s"] < 1.0

    class Blind(_ScriptedTask):
        def observe(self, cap: Any, n_points: int) -> Observation:
            raise ContractError("depth image is empty")

    record = run_episode(Blind(), OracleEstimator(), _Saying(), 1, CONFIG)  # type: ignore[arg-type]
    assert (record.failure, record.error, record.success) == ("bad_observation", "depth image is empty", False)
    assert record.estimate is None and record.timing["estimate_s"] == 0.0
    assert record.timing["policy_s"] == 0.0 and record.timing["sim_s"] == 0.0
    assert set(record.timing) == {"estimate_s", "policy_s", "sim_s", "episode_s"}

    class Garbage(OracleEstimator):
        def estimate(self, obs: Observation) -> Any:
            return 42

    record = run_episode(_ScriptedTask(), Garbage(), _Saying(), 1, CONFIG)  # type: ignore[arg-type]
    assert record.failure == "estimator_failure"
    assert record.error == "ContractError: estimate() returned int, not ArticulationEstimate"
    assert 0.0 <= record.timing["estimate_s"] < 1.0
    assert set(record.timing) == {"estimate_s", "policy_s", "sim_s", "episode_s"}


@pytest.mark.parametrize("blind", [False, True])
def test_a_rerun_directory_gets_one_recording_per_seed_with_the_observed_cloud(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch, blind: bool
) -> None:
    """``run_episode(rerun_dir=...)`` creates the directory (nested too), writes
    ``<seed>.rrd`` for the record it returns, with the cloud the estimator saw (camera frame), or
    an empty (0, 3) cloud when there was no observation."""
    from harness.contract import ContractError
    from harness.eval import rerun_log

    written: list[tuple[Any, EpisodeRecord, np.ndarray]] = []
    monkeypatch.setattr(rerun_log, "write_episode", lambda path, rec, pts: written.append((path, rec, pts)))

    class Blind(_ScriptedTask):
        def observe(self, cap: Any, n_points: int) -> Observation:
            raise ContractError("depth image is empty")

    task = Blind() if blind else _ScriptedTask(success_at=1)
    out = tmp_path / "runs" / "rerun"
    record = run_episode(task, OracleEstimator(), _Recorder(), 13, CONFIG, rerun_dir=out)  # type: ignore[arg-type]
    assert out.is_dir() and len(written) == 1
    path, rec, points = written[0]
    assert path == out / "13.rrd" and rec is record
    if blind:
        assert points.shape == (0, 3) and record.failure == "bad_observation"
    else:
        np.testing.assert_array_equal(points, task.obs.points)
    # without a directory nothing is written
    run_episode(_ScriptedTask(success_at=1), OracleEstimator(), _Recorder(), 14, CONFIG)  # type: ignore[arg-type]
    assert len(written) == 1


def test_the_rerun_recording_is_written_per_seed_for_a_plan_of_any_shape(tmp_path: Any) -> None:
    """The real writer: an ``.rrd`` file (rerun's magic bytes) per seed, the second beside the
    first; a plugin policy's plan without the built-in policy's keys is no error."""
    pytest.importorskip("rerun")
    for seed in (3, 4):
        run_episode(_ScriptedTask(success_at=2), OracleEstimator(), _Recorder(), seed, CONFIG, rerun_dir=tmp_path)  # type: ignore[arg-type]
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["3.rrd", "4.rrd"]
    assert all((tmp_path / f).read_bytes()[:4] == b"RRF2" for f in files)


def test_a_task_that_breaks_the_boundary_is_a_clear_error() -> None:
    """A plugin task without a member the loop calls, or whose step info lacks ``progress``,
    fails with a ContractError naming it, not an AttributeError or KeyError from the loop."""
    from harness.contract import ContractError

    class NoRobot(_ScriptedTask):
        def __getattribute__(self, name: str) -> Any:
            if name == "robot_state":
                raise AttributeError(name)
            return super().__getattribute__(name)

    with pytest.raises(ContractError, match="task NoRobot lacks robot_state of the Task protocol"):
        run_episode(NoRobot(), OracleEstimator(), _Recorder(), 1, CONFIG)  # type: ignore[arg-type]

    class NoProgress(_ScriptedTask):
        def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
            out = super().step(action)
            info = dict(out[4])
            info.pop("progress")
            return (*out[:4], info)

    with pytest.raises(ContractError, match="the task's info lacks progress"):
        run_episode(NoProgress(), OracleEstimator(), _Recorder(), 1, CONFIG)  # type: ignore[arg-type]
