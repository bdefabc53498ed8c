"""Benchmark (``apeloop bench-dicart``): DICArt estimate latency and its share of an episode.

Two measurements on held-out test episodes of the category's task:

- latency: ``estimate()`` wall time on ``repeats`` rendered observations (the first call, which
  loads the checkpoint, is left out), median with min and max;
- share: ``episodes`` whole closed-loop episodes (estimate, plan, simulate) through the harness's
  episode loop; the median over episodes of estimate time / episode time.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from dicart.checkpoint import DEFAULT_STEPS
from dicart.errors import ConfigError
from dicart.estimator import DICArtEstimator
from harness.contract import CATEGORIES


def run(
    category: str,
    steps: int = DEFAULT_STEPS,
    hypotheses: int = 1,
    repeats: int = 20,
    checkpoint: str | None = None,
    episodes: int = 10,
) -> dict[str, Any]:
    """Latency of ``estimate()`` and its share of closed-loop episodes (see the module doc).

    Returns:
        ``median_s``, ``min_s``, ``max_s`` (seconds per estimate), ``median_episode_s`` and
        ``median_share`` (None without episodes), with the arguments.
    """
    if repeats < 1:
        raise ConfigError(f"repeats must be >= 1, got {repeats}")
    from harness.eval import EvalConfig, episode_seeds, make_policy, make_task_env, run_episode

    spec = f"dicart:steps={steps},hypotheses={hypotheses}" + (f",checkpoint={checkpoint}" if checkpoint else "")
    config = EvalConfig(CATEGORIES.get(category).task_id, spec, episodes=max(episodes, 1))
    env = make_task_env(config)
    est = DICArtEstimator(checkpoint=checkpoint, steps=steps, hypotheses=hypotheses)
    times = []
    try:
        for i, seed in enumerate(episode_seeds(config.seed, repeats + 1)):
            env.reset(seed=seed)
            obs = env.unwrapped.observe(n_points=config.n_points)
            est.reset(seed)
            t0 = time.perf_counter()
            est.estimate(obs)
            if i > 0:  # the first call loads the checkpoint
                times.append(time.perf_counter() - t0)
        shares, episode_s = [], []
        policy = make_policy(config.policy)
        for seed in episode_seeds(config.seed, episodes):
            record = run_episode(env, est, policy, seed, config)
            episode_s.append(record.timing["episode_s"])
            shares.append(record.timing["estimate_s"] / record.timing["episode_s"])
    finally:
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
