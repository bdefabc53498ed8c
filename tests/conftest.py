"""Shared fixtures, and the test tiers: every test is ``unit`` (no simulator), ``sim`` (builds
task environments) or ``slow`` (training, many episodes); a test without a tier is an error."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest

from harness.contract import CATEGORIES, TASKS

TIERS = ("unit", "sim", "slow")


def pytest_configure(config: pytest.Config) -> None:
    # derived URDFs of user assets go to a cache; keep the suite's out of the user's home
    if "APELOOP_CACHE" not in os.environ:
        os.environ["APELOOP_CACHE"] = tempfile.mkdtemp(prefix="apeloop-test-cache-")


def pytest_report_header(config: pytest.Config) -> str:
    from tests.reproducibility import describe

    return describe()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    untiered = [item.nodeid for item in items if not any(item.get_closest_marker(t) for t in TIERS)]
    if untiered:
        raise pytest.UsageError(f"tests without a tier marker {TIERS}: {untiered[:10]}")


@pytest.fixture(scope="session", params=[CATEGORIES.get(n).task_id for n in ("drawer", "laptop")])
def task_env(request: pytest.FixtureRequest) -> Iterator[Any]:
    """A CPU environment of each task with no observation rendering (tests call capture()), as
    the harness makes it: the task class comes from the registry, which registers it."""
    import gymnasium as gym

    TASKS.get(request.param)
    env = gym.make(request.param, obs_mode="none")
    yield env
    env.close()
