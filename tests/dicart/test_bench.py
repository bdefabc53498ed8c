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


def test_trace_records_every_step_and_its_last_anytime_estimate_is_the_estimate(tiny_laptop_model: Path) -> None:
    from dicart import trace

    r = trace.run("laptop", steps=(3,), variants=("flow", "commit"), observations=1, checkpoint=str(tiny_laptop_model))
    assert set(r["traces"]) == {"flow/steps-3", "commit/steps-3"}
    for name, tr in r["traces"].items():
        assert tr["t"] == [100, 67, 33], name  # the evenly spaced steps from T
        assert tr["masked"][-1] == 0.0  # the last step decodes every token
        assert all(0 <= c <= 12 for c in tr["changed"])  # a laptop has 12 tokens
        assert tr["agree_final"][-1] == 1.0
        assert all(r_ <= c for r_, c in zip(tr["revised"], tr["changed"], strict=True))
    # flow decodes every token from the last step's prediction: stopping there is the estimate
    flow = r["traces"]["flow/steps-3"]
    assert flow["target_rot_deg"][-1] == pytest.approx(flow["final"]["target_rot_deg_mean"])
    assert flow["target_trans_m"][-1] == pytest.approx(flow["final"]["target_trans_m_mean"])
    assert "| flow/steps-3 |" in trace.to_markdown(r)
