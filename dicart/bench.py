"""Benchmark (``apeloop bench-dicart``): DICArt estimate latency and its share of an episode.

Two measurements on held-out test episodes of the category's task:

- latency: ``estimate()`` wall time on ``repeats`` rendered observations (the first call, which
  loads the checkpoint, is left out), median with min and max;
- share: ``episodes`` whole closed-loop episodes (estimate, plan, simulate) through the harness's
  runner; the median over episodes of estimate time / episode time.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from dicart.data import TASK_OF
from dicart.estimator import DICArtEstimator


def run(
    category: str,
    steps: int = 100,
    hypotheses: int = 1,
    repeats: int = 20,
    checkpoint: str | None = None,
    episodes: int = 10,
) -> dict[str, Any]:
    """Latency of ``estimate()`` and its share of closed-loop episodes (see the module doc)."""
    from harness.runner import EvalConfig, episode_seeds, make_observation, make_task_env, run_episode
    from policies.grasp_pull import GraspPullPolicy

    spec = f"dicart:steps={steps},hypotheses={hypotheses}" + (f",checkpoint={checkpoint}" if checkpoint else "")
    config = EvalConfig(TASK_OF[category], spec, episodes=max(episodes, 1))
    env = make_task_env(config)
    est = DICArtEstimator(checkpoint=checkpoint, steps=steps, hypotheses=hypotheses)
    times = []
    for i, seed in enumerate(episode_seeds(config.seed, repeats + 1)):
        env.reset(seed=seed)
        base: Any = env.unwrapped
        obs = make_observation(base, base.capture(), seed, config)
        est.reset(seed)
        t0 = time.perf_counter()
        est.estimate(obs)
        if i > 0:  # the first call loads the checkpoint
            times.append(time.perf_counter() - t0)
    shares, episode_s = [], []
    policy = GraspPullPolicy()
    for seed in episode_seeds(config.seed, episodes):
        record = run_episode(env, est, policy, seed, config)
        episode_s.append(record["timing"]["episode_s"])
        shares.append(record["timing"]["estimate_s"] / record["timing"]["episode_s"])
    env.close()
    return {
        "category": category,
        "steps": steps,
        "hypotheses": hypotheses,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
        "episodes": episodes,
        "median_episode_s": statistics.median(episode_s) if episode_s else None,
        "median_share": statistics.median(shares) if shares else None,
    }
