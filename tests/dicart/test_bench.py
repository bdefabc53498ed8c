"""``apeloop bench-dicart``: latency and share of closed-loop episodes (simulator)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dicart import bench
from dicart.errors import ConfigError

pytestmark = pytest.mark.sim


def test_bench_measures_latency_and_share_of_closed_loop_episodes(tiny_laptop_model: Path) -> None:
    r = bench.run("laptop", steps=3, repeats=2, checkpoint=str(tiny_laptop_model), episodes=1)
    assert r["repeats"] == 2 and r["episodes"] == 1
    assert 0 < r["min_s"] <= r["median_s"] <= r["max_s"]
    assert 0 < r["median_share"] < 1 and r["median_episode_s"] > r["min_s"]
    with pytest.raises(ConfigError, match="repeats"):
        bench.run("laptop", repeats=0)
