"""Success, progress and blow-ups where a Gymnasium user of the tasks meets them: the
environment's own ``info``, with the joints set in the simulator."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

import tasks.envs  # noqa: F401  (registers the tasks)

pytestmark = pytest.mark.sim


def _set(base: Any, part: str, state: float) -> None:
    """Joint ``part`` at ``state`` from its lower limit (what ``joint_states`` reads)."""
    q = base.object.get_qpos().clone()
    i = base._joint_index[part]
    q[0, i] = float(base._lower[i]) + state
    base.object.set_qpos(q)


def test_the_laptop_info_counts_the_success_angle_exactly_and_progress_from_the_start() -> None:
    env = gym.make("OpenLaptop-v2", obs_mode="none")
    try:
        env.reset(seed=2)
        base: Any = env.unwrapped
        start, amount = base.joint_states()[0], base.success_amount
        assert np.deg2rad(30) <= start <= np.deg2rad(70)  # the lid starts partly open
        for angle, opened in ((0.9 * amount, False), (amount - np.deg2rad(1), False), (amount + np.deg2rad(0.5), True)):
            _set(base, "lid", angle)
            info = base.evaluate()
            assert bool(info["success"][0]) is opened, np.rad2deg(angle)
            assert float(info["progress"][0]) == pytest.approx(angle - start, abs=1e-4)
            assert float(info["lid_angle"][0]) == pytest.approx(angle, abs=1e-4)
    finally:
        env.close()


def test_the_drawer_info_measures_progress_from_the_start_and_a_blow_up_is_no_success() -> None:
    env = gym.make("OpenDrawer-v2", obs_mode="none")
    try:
        for seed in range(40):  # an episode whose target drawer starts ajar
            env.reset(seed=seed)
            base: Any = env.unwrapped
            start = base.joint_states()[base._joint_index[base.target_part]]
            if start > 0.01:
                break
        else:
            pytest.fail("no episode in 40 starts with its target drawer ajar")
        amount = base.success_amount
        _set(base, base.target_part, start + amount - 0.005)  # more than the amount from closed
        info = base.evaluate()
        assert float(info["progress"][0]) == pytest.approx(amount - 0.005, abs=1e-4)
        assert not bool(info["success"][0])  # but short of it from where it started
        _set(base, base.target_part, start + amount + 0.005)
        assert bool(base.evaluate()["success"][0])
        _set(base, base.target_part, 100.0)  # far past the slide's end: what a blow-up leaves
        info = base.evaluate()
        assert bool(info["unstable"][0]) and bool(info["fail"][0]) and not bool(info["success"][0])
        info = env.step(torch.zeros(env.action_space.shape))[4]
        assert not bool(info["success"][0])
    finally:
        env.close()
