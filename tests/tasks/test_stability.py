"""A physics blow-up (a joint state not finite or past its limits) is its own failure, never a success."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch

from harness.eval.config import EvalConfig
from harness.eval.episode import run_episode
from harness.eval.factory import make_estimator, make_policy, make_task_env
from tasks.kits import LAPTOP
from tasks.placement import beyond_limits


@pytest.mark.unit
def test_beyond_limits_allows_solver_slack_and_flags_blow_ups() -> None:
    lim = np.array([[0.0, 2.0], [0.0, 0.3]])
    assert not beyond_limits([1.0, 0.1], lim)
    assert not beyond_limits([2.09, 0.309], lim)  # 5 % of the range: 0.1 rad, 0.015 m
    assert beyond_limits([2.11, 0.1], lim)
    assert beyond_limits([1.0, -0.016], lim) and not beyond_limits([1.0, -0.014], lim)  # 5 % of 0.3 m
    assert beyond_limits([15_871.0, 0.1], lim)  # the recorded blow-up of a real laptop
    assert beyond_limits([np.nan, 0.1], lim) and beyond_limits([1.0, np.inf], lim)


@pytest.mark.sim
def test_a_lid_past_its_limit_fails_the_task_and_the_episode(monkeypatch: pytest.MonkeyPatch) -> None:
    config = EvalConfig(LAPTOP.task_id, "oracle", episodes=1)
    env = make_task_env(config)
    try:
        env.reset(seed=0)
        task = env.unwrapped
        info = task.evaluate()
        assert not bool(info["unstable"][0]) and not bool(info["fail"][0])
        qpos = task.object.get_qpos().clone()
        qpos[0, 0] = 1000.0  # far past the hinge's limit: what a blow-up leaves behind
        task.object.set_qpos(qpos)
        info = task.evaluate()
        assert bool(info["unstable"][0]) and bool(info["fail"][0]) and not bool(info["success"][0])

        # in an episode: the first step that reports a blow-up ends it as sim_unstable
        real_step = env.step

        def exploding_step(action: Any) -> Any:
            out = real_step(action)
            info = dict(out[4])
            info["unstable"], info["success"] = torch.tensor([True]), torch.tensor([True])
            return (*out[:4], info)

        monkeypatch.setattr(env, "step", exploding_step)
        record = run_episode(env, make_estimator("oracle"), make_policy(config.policy), 0, config)
        assert record.failure == "sim_unstable" and record.success is False and record.steps == 1
    finally:
        env.close()
