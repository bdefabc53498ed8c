"""Benchmark: DICArt estimate latency (median over repeated runs) on rendered observations."""

from __future__ import annotations

import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

from dicart.data import TASK_OF
from dicart.estimator import DICArtEstimator
from harness.contract import Goal, Observation
from tasks.points import object_points


def run(
    category: str, steps: int = 100, hypotheses: int = 1, repeats: int = 20, checkpoint: str | None = None
) -> dict[str, Any]:
    """Median and spread of ``estimate()`` wall time for ``repeats`` seeded observations."""
    import tasks  # noqa: F401

    env = gym.make(TASK_OF[category], obs_mode="none")
    est = DICArtEstimator(checkpoint=checkpoint, steps=steps, hypotheses=hypotheses)
    times = []
    for seed in range(repeats + 1):
        env.reset(seed=seed)
        base: Any = env.unwrapped
        cap = base.capture()
        pc = object_points(cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng(seed))
        obs = Observation(
            cap.depth, cap.mask, cap.intrinsics, cap.extrinsics, category, Goal(base.target_part, 0.0), pc.points
        )
        est.reset(seed)
        t0 = time.perf_counter()
        est.estimate(obs)
        if seed > 0:  # the first call loads the checkpoint
            times.append(time.perf_counter() - t0)
    env.close()
    return {
        "category": category,
        "steps": steps,
        "hypotheses": hypotheses,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
    }
