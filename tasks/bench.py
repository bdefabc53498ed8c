"""Benchmark: reset-and-render time and control steps per second, beside ManiSkill's PushCube-v1.

Each task is timed in its own freshly made environment, in the same process and run, so the
ratios compare like with like on a shared, noisy machine. Reported numbers are medians over
``repeats`` rounds.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import gymnasium as gym
import mani_skill.envs  # noqa: F401  (registers PushCube-v1)
import numpy as np

import tasks
import tasks.envs  # registers the tasks with Gymnasium

REFERENCE = "PushCube-v1"


def _time_task(task_id: str, resets: int, steps: int, repeats: int) -> dict[str, float]:
    kwargs: dict[str, Any] = {"obs_mode": "none", "sim_backend": "cpu", "control_mode": "pd_joint_pos"}
    camera = {"width": 320, "height": 240}
    if task_id == REFERENCE:
        kwargs["sensor_configs"] = camera
    env = gym.make(task_id, **kwargs)
    base: Any = env.unwrapped
    env.reset(seed=0)
    reset_render, step_rates = [], []
    for r in range(repeats):
        t0 = time.perf_counter()
        for i in range(resets):
            env.reset(seed=1000 * r + i)
            base.scene.update_render(update_sensors=True, update_human_render_cameras=False)
            for sensor in base._sensors.values():
                sensor.capture()
                sensor.get_obs(rgb=False, depth=True, position=False, segmentation=True)
        reset_render.append((time.perf_counter() - t0) / resets)
        action = np.asarray(base.agent.robot.get_qpos()[0, :8].cpu().numpy(), dtype=np.float32)
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        step_rates.append(steps / (time.perf_counter() - t0))
    env.close()
    return {"reset_render_s": statistics.median(reset_render), "steps_per_s": statistics.median(step_rates)}


def run(resets: int = 5, steps: int = 200, repeats: int = 3) -> dict[str, dict[str, float]]:
    """Time every apeloop task and the reference; returns {task: {metric: value, ratio...}}."""
    results = {tid: _time_task(tid, resets, steps, repeats) for tid in (REFERENCE, *tasks.TASK_IDS)}
    ref = results[REFERENCE]
    for tid in tasks.TASK_IDS:
        results[tid]["reset_render_ratio"] = results[tid]["reset_render_s"] / ref["reset_render_s"]
        results[tid]["steps_ratio"] = results[tid]["steps_per_s"] / ref["steps_per_s"]
    return results


def format_table(results: dict[str, dict[str, float]]) -> str:
    """A plain-text table of :func:`run`'s results."""
    lines = [f"{'task':<16} {'reset+render s':>15} {'ratio':>7} {'steps/s':>9} {'ratio':>7}"]
    for tid, r in results.items():
        lines.append(
            f"{tid:<16} {r['reset_render_s']:>15.4f} {r.get('reset_render_ratio', 1.0):>7.2f} "
            f"{r['steps_per_s']:>9.1f} {r.get('steps_ratio', 1.0):>7.2f}"
        )
    return "\n".join(lines)
