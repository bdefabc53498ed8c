"""Shared fixtures: one environment per task for the whole session (creation compiles shaders)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import pytest

import tasks


@pytest.fixture(scope="session", params=tasks.TASK_IDS)
def task_env(request: pytest.FixtureRequest) -> Iterator[Any]:
    """A CPU environment of each task with no observation rendering (tests call capture())."""
    env = gym.make(request.param, obs_mode="none")
    yield env
    env.close()
