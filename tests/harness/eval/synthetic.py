"""Synthetic episodes for run directories without the simulator: ``run_eval`` with its episode
source replaced, so tests of shards and merges write real run directories in milliseconds."""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import pytest

from harness.eval import runner
from harness.eval.config import EvalConfig
from harness.eval.records import EpisodeRecord
from tasks.kits import DRAWER


def synthetic_record(seed: int) -> EpisodeRecord:
    """A record that depends only on its seed, timings included (so any run of it agrees)."""
    success = seed % 3 != 0
    timing = {"estimate_s": 0.01 * (seed % 7), "policy_s": 0.02, "sim_s": 0.3 + 0.01 * (seed % 5), "episode_s": 0.5}
    return EpisodeRecord(seed, success, None if success else "missed_grasp", None, timing, instance=f"i{seed % 4}")


def fake_episodes(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """Make ``run_eval`` record :func:`synthetic_record` for each seed; returns the list of seed
    lists it is asked to run (one per run)."""
    asked: list[list[int]] = []

    def records(config: EvalConfig, seeds: list[int], *args: Any, **kwargs: Any) -> Iterator[EpisodeRecord]:
        asked.append(list(seeds))
        yield from (synthetic_record(s) for s in seeds)

    monkeypatch.setattr(runner, "_records", records)
    monkeypatch.setattr(runner, "make_policy", lambda spec: None)  # no policy is built (its import is slow)
    monkeypatch.setattr(runner, "task_class", lambda task: SimpleNamespace(category=DRAWER))  # nor the task
    return asked
