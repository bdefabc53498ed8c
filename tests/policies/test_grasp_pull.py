"""The grasp-and-pull policy as the Policy protocol: plans from an estimate, plays them step by
step, and classifies failures from the robot's state alone (no simulator: the robot's states
are made up to stage each failure)."""

from __future__ import annotations

import gzip
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.contract import ArticulationEstimate, Goal, PolicyError, RobotState
from harness.contract.geometry import make_pose
from policies.grasp_pull import FAILURE_CLASSES, GRIPPER_CLOSED, GraspPullPolicy

pytestmark = pytest.mark.unit

REFERENCE = Path(__file__).parents[1] / "fixtures" / "reference" / "records.jsonl.gz"
REST = np.array([0.0, -0.609, 0.0, -1.795, 0.0, 1.186, np.pi / 4, 0.04, 0.04])  # tasks.base.PANDA_REST
BASE = make_pose(translation=[-0.615, 0.0, -0.35])  # tasks.base.ROBOT_BASE


def _reference(task: str) -> dict[str, Any]:
    with gzip.open(REFERENCE, "rt") as fh:
        rows = [json.loads(line) for line in fh]
    return next(r["record"] for r in rows if r["task"] == task and r["estimator"] == "oracle")


@pytest.fixture(scope="module")
def policy() -> GraspPullPolicy:
    return GraspPullPolicy()


def _robot(gap: float = 0.08, tcp: Any = (0.0, 0.0, 0.5)) -> RobotState:
    q = REST.copy()
    q[7:] = gap / 2
    return RobotState(q, np.asarray(tcp, dtype=float), BASE)


def _start(policy: GraspPullPolicy, task: str) -> dict[str, Any]:
    record = _reference(task)
    estimate = ArticulationEstimate.from_dict(record["estimate"])
    return policy.start(estimate, Goal(record["target_part"], 0.15), _robot())


def _play(policy: GraspPullPolicy, plan: dict[str, Any], state: Callable[[str, int], RobotState]) -> int:
    """Act until the policy is done; after the k-th action of a segment of phase p, the robot is
    ``state(p, k)``. Returns the number of actions."""
    assert policy._plan is not None
    phases = [seg.phase for seg in policy._plan.segments for _ in range(seg.steps)]
    robot, n = _robot(), 0
    while (action := policy.act(robot)) is not None:
        assert action.shape == (8,) and action.dtype == np.float32
        robot = state(phases[n], n)
        n += 1
    return n


def test_the_plan_from_an_estimate_is_the_recorded_one(policy: GraspPullPolicy) -> None:
    """A lid's waypoints depend on the estimate only: the reference episode's estimate gives its
    plan (a drawer's also read the observation: tests/policies/test_handles_sim.py)."""
    task = "OpenLaptop-v2"
    want = _reference(task)["plan"]
    got = _start(policy, task)
    assert got["strategy"] == want["strategy"] and got["tilt_deg"] == want["tilt_deg"]
    np.testing.assert_allclose(got["grasp_point"], want["grasp_point"], atol=1e-9)
    np.testing.assert_allclose(got["waypoints"], want["waypoints"], atol=1e-9)


def test_the_plan_is_played_segment_by_segment(policy: GraspPullPolicy) -> None:
    _start(policy, "OpenDrawer-v2")
    assert policy._plan is not None
    n = _play(policy, {}, lambda phase, k: _robot())
    assert n == sum(seg.steps for seg in policy._plan.segments)
    assert policy.act(_robot()) is None  # done stays done


def _drawer_outcome(policy: GraspPullPolicy, state: Callable[[str, int], RobotState], success: bool = False) -> Any:
    plan = _start(policy, "OpenDrawer-v2")
    grasp = np.asarray(plan["grasp_point"])

    def at_grasp(phase: str, k: int) -> RobotState:
        robot = state(phase, k)
        return robot if robot.tcp[2] != 0.5 else _robot(robot.finger_gap, grasp)

    _play(policy, plan, at_grasp)
    return policy.outcome(success, [0.0])


def test_fingers_that_close_on_nothing_are_a_missed_grasp(policy: GraspPullPolicy) -> None:
    out = _drawer_outcome(policy, lambda phase, k: _robot(0.08 if phase == "approach" else 0.001))
    assert out.failure == "missed_grasp" and out.diagnostics["grasp_tracking_error_m"] == pytest.approx(0.0)


def test_a_handle_lost_while_pulling_is_a_slip(policy: GraspPullPolicy) -> None:
    gaps = {"approach": 0.08, "grasp": 0.01, "pull": 0.001}
    assert _drawer_outcome(policy, lambda phase, k: _robot(gaps[phase])).failure == "grasp_slipped"


def test_a_held_handle_that_did_not_open_is_a_timeout(policy: GraspPullPolicy) -> None:
    assert _drawer_outcome(policy, lambda phase, k: _robot(0.01)).failure == "timeout"
    # at the thresholds: 2 mm after closing is not a miss, under 3 mm after closing is no hold to lose
    assert _drawer_outcome(policy, lambda phase, k: _robot(0.002)).failure == "timeout"
    gaps = {"approach": 0.08, "grasp": 0.0029, "pull": 0.001}
    assert _drawer_outcome(policy, lambda phase, k: _robot(gaps[phase])).failure == "timeout"


def test_a_hand_blocked_short_of_the_handle_is_a_collision(policy: GraspPullPolicy) -> None:
    plan = _start(policy, "OpenDrawer-v2")
    off = np.asarray(plan["grasp_point"]) + np.array([0.031, 0.0, 0.0])
    _play(policy, plan, lambda phase, k: _robot(0.01, off))
    out = policy.outcome(False, [0.0])
    assert out.failure == "collision" and out.diagnostics["grasp_tracking_error_m"] == pytest.approx(0.031)
    _start(policy, "OpenDrawer-v2")
    near = np.asarray(plan["grasp_point"]) + np.array([0.029, 0.0, 0.0])
    _play(policy, plan, lambda phase, k: _robot(0.01, near))
    assert policy.outcome(False, [0.0]).failure == "timeout"


def test_success_is_no_failure_whatever_the_robot_did(policy: GraspPullPolicy) -> None:
    assert _drawer_outcome(policy, lambda phase, k: _robot(0.001), success=True).failure is None


def test_an_episode_that_ends_inside_a_segment_is_judged_on_it(policy: GraspPullPolicy) -> None:
    plan = _start(policy, "OpenDrawer-v2")
    assert policy._plan is not None
    close_at = next(i for i, s in enumerate(policy._plan.segments) if s.phase == "grasp")
    before = sum(s.steps for s in policy._plan.segments[:close_at])
    robot = _robot(0.08, plan["grasp_point"])
    for _ in range(before + 1):  # into the grasp segment, then the episode ends
        action = policy.act(robot)
        assert action is not None
    assert action[7] == np.float32(GRIPPER_CLOSED)
    policy.stop(_robot(0.001, plan["grasp_point"]))
    assert policy.act(robot) is None
    assert policy.outcome(False, [0.0]).failure == "missed_grasp"


def test_a_lid_that_never_moved_is_a_missed_grasp(policy: GraspPullPolicy) -> None:
    plan = _start(policy, "OpenLaptop-v2")
    _play(policy, plan, lambda phase, k: _robot(0.0, plan["grasp_point"]))
    assert policy.outcome(False, [0.0, np.deg2rad(4.9)]).failure == "missed_grasp"
    assert policy.outcome(False, [0.0, np.deg2rad(5.1)]).failure == "timeout"


def test_an_unreachable_part_is_no_ik_solution(policy: GraspPullPolicy) -> None:
    record = _reference("OpenDrawer-v2")
    far = ArticulationEstimate.from_dict(record["estimate"]).transformed(make_pose(translation=[3.0, 0.0, 0.0]))
    with pytest.raises(PolicyError) as info:
        policy.start(far, Goal(record["target_part"], 0.15), _robot())
    assert info.value.failure == "no_ik_solution" and info.value.failure in FAILURE_CLASSES


def test_policy_options_come_from_the_spec() -> None:
    assert GraspPullPolicy(pull_distance=0.3).config.pull_distance == 0.3
    with pytest.raises(TypeError):
        GraspPullPolicy(no_such_option=1)
