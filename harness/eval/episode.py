"""One closed-loop episode: reset, observe, estimate, act until done, record.

The task renders the observation and answers the robot's state; the estimator sees only the
observation; the policy sees only the estimate (world frame), the goal and the robot. Ground
truth goes to the metrics, and to apeloop's own oracles through the privileged channel.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from harness.contract.errors import ContractError
from harness.contract.estimator import Estimator
from harness.contract.geometry import invert_pose
from harness.contract.policy import Policy, PolicyError
from harness.contract.task import StepResult, Task, check_task
from harness.contract.types import ArticulationEstimate
from harness.eval.config import EvalConfig
from harness.eval.factory import is_privileged
from harness.eval.isolation import EstimatorTimeout
from harness.eval.records import EpisodeRecord
from harness.metrics.pose import articulation_errors


def run_episode(
    env: Any, estimator: Estimator, policy: Policy, seed: int, config: EvalConfig, rerun_dir: Path | None = None
) -> EpisodeRecord:
    """Run one seeded episode and return its record; with ``rerun_dir``, also write
    ``<rerun_dir>/<seed>.rrd``."""
    record, points = _episode(env, estimator, policy, seed, config)
    if rerun_dir is not None:
        from harness.eval.rerun_log import write_episode

        rerun_dir.mkdir(parents=True, exist_ok=True)
        write_episode(rerun_dir / f"{seed}.rrd", record, np.zeros((0, 3)) if points is None else points)
    return record


def _episode(
    env: Any, estimator: Estimator, policy: Policy, seed: int, config: EvalConfig
) -> tuple[EpisodeRecord, np.ndarray | None]:
    """The episode's record and the observed cloud (camera frame; None if there was none)."""
    t_start = time.perf_counter()
    env.reset(seed=seed)
    task = check_task(env.unwrapped)
    timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0}
    cap = task.capture()
    gt_world: ArticulationEstimate = task.ground_truth()
    fields: dict[str, Any] = {
        "seed": seed,
        "instance": task.instance_id,
        "target_part": task.target_part,
        "success_amount": task.goal.amount,
        "success": False,
        "failure": None,
        "error": None,
        "timing": timing,
        "ground_truth": gt_world,
        "camera_extrinsics": np.asarray(cap.extrinsics, dtype=np.float64),
        "visible_ratio": dict(task.visible_ratio(cap)),
    }

    def finish(**more: Any) -> EpisodeRecord:
        fields.update(more)
        state = StepResult.from_info(task.evaluate())
        fields["success"] = state.success and fields["failure"] is None
        fields["progress"] = state.progress
        timing["episode_s"] = time.perf_counter() - t_start
        return EpisodeRecord(**fields)

    try:
        obs = task.observe(cap, n_points=config.n_points)
    except ContractError as exc:
        return finish(failure="bad_observation", error=str(exc)), None
    t0 = time.perf_counter()
    try:
        estimator.reset(seed)
        if is_privileged(estimator):
            estimator.receive_ground_truth(gt_world.transformed(cap.extrinsics))
        t0 = time.perf_counter()
        est_cam = estimator.estimate(obs)
        if not isinstance(est_cam, ArticulationEstimate):
            raise ContractError(f"estimate() returned {type(est_cam).__name__}, not ArticulationEstimate")
        est_world = est_cam.transformed(invert_pose(cap.extrinsics))
        est_world.part(task.target_part)
        est_world.joint_of(task.target_part)
    except Exception as exc:  # an estimator's failure is recorded, never fatal
        timing["estimate_s"] = time.perf_counter() - t0
        failure = "estimator_timeout" if isinstance(exc, EstimatorTimeout) else "estimator_failure"
        return finish(failure=failure, error=f"{type(exc).__name__}: {exc}"), obs.points
    timing["estimate_s"] = time.perf_counter() - t0
    fields.update(estimate=est_world, errors=articulation_errors(est_world, gt_world))
    t0 = time.perf_counter()
    try:
        policy.observe(obs)
        plan = policy.start(est_world, task.goal, task.robot_state())
    except PolicyError as exc:
        timing["policy_s"] = time.perf_counter() - t0
        return finish(failure=exc.failure, error=str(exc)), obs.points
    timing["policy_s"] = time.perf_counter() - t0
    fields["plan"] = plan
    return finish(**_act(env, task, policy, timing)), obs.points


def _act(env: Any, task: Task, policy: Policy, timing: dict[str, float]) -> dict[str, Any]:
    """Step the simulator with the policy's actions until it is done, the task succeeds or time
    runs out; returns the record's execution fields."""
    t0 = time.perf_counter()
    tcp_trace: list[list[float]] = []
    progress_trace: list[float] = []
    success = unstable = False
    robot = task.robot_state()
    while (action := policy.act(robot)) is not None:
        _, _, terminated, truncated, info = env.step(action)
        step = StepResult.from_info(info)
        robot = task.robot_state()
        tcp_trace.append(robot.tcp.tolist())
        progress_trace.append(step.progress)
        success, unstable = step.success, step.unstable
        if success or unstable or bool(truncated) or bool(terminated):
            policy.stop(robot)
            break
    timing["sim_s"] = time.perf_counter() - t0
    outcome = policy.outcome(success, progress_trace)
    return {
        # a physics blow-up is the simulator's failure, whatever the policy did
        "failure": "sim_unstable" if unstable else outcome.failure,
        "trace": {"tcp": tcp_trace, "progress": progress_trace},
        "steps": len(tcp_trace),
        "diagnostics": dict(outcome.diagnostics),
    }
