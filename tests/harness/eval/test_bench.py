"""The evaluation-loop benchmarks (harness.eval.bench): their arithmetic against hand-made
arrivals, and short real runs timed from outside."""

from __future__ import annotations

from pathlib import Path

import pytest

from harness.eval import bench
from harness.eval.config import RunError


@pytest.mark.unit
def test_start_up_excluded_is_the_steady_rate_over_all_episodes() -> None:
    # 2 workers ready at 5 s, 1 s episodes: records at 6, 6, 7, 7, 8, 8 (6 episodes in 3 s of steady work)
    assert bench.excluded_s([6.0, 6.0, 7.0, 7.0, 8.0, 8.0], workers=2) == pytest.approx(3.0)
    # one worker, 0.5 s episodes after 4 s of start-up: 4 episodes, 2 s of work
    assert bench.excluded_s([4.5, 5.0, 5.5, 6.0], workers=1) == pytest.approx(2.0)
    with pytest.raises(RunError, match="more episodes than workers"):
        bench.excluded_s([3.0, 3.0], workers=2)


@pytest.mark.unit
def test_warm_episode_leaves_out_each_workers_first() -> None:
    records = [{"timing": {"episode_s": s}} for s in (9.0, 8.0, 1.0, 3.0, 2.0)]
    assert bench.warm_episode_s(records, workers=2) == 2.0
    assert bench.warm_episode_s(records, workers=1) == 2.5
    with pytest.raises(RunError, match="more episodes than workers"):
        bench.warm_episode_s(records[:2], workers=2)


@pytest.mark.unit
def test_comparable_drops_timings_and_latency_only() -> None:
    record = {
        "seed": 3,
        "success": True,
        "timing": {"episode_s": 0.4},
        "estimate": {"parts": [1], "diagnostics": {"latency_s": 0.1, "hypotheses": 1}},
    }
    assert bench.comparable(record) == {
        "seed": 3,
        "success": True,
        "estimate": {"parts": [1], "diagnostics": {"hypotheses": 1}},
    }
    assert record["estimate"]["diagnostics"]["latency_s"] == 0.1  # type: ignore[index]  # not modified
    assert bench.comparable({"seed": 1, "estimate": None}) == {"seed": 1, "estimate": None}


@pytest.mark.unit
def test_same_records_pairs_by_seed_whatever_the_order() -> None:
    a = [{"seed": s, "success": s % 2 == 0, "timing": {"episode_s": 0.1 * s}} for s in (4, 1, 7)]
    b = [{**r, "timing": {"episode_s": 9.0}} for r in reversed(a)]
    assert bench.same_records(a, b)
    assert not bench.same_records(a, [*b[:2], {**b[2], "success": not b[2]["success"]}])
    assert not bench.same_records(a, b[:2])


@pytest.mark.sim
def test_a_failing_run_is_one_line_naming_its_error(tmp_path: Path) -> None:
    with pytest.raises(RunError, match=r"failed: apeloop eval: error: unknown task 'Nope'"):
        bench.timed_eval(["--task", "Nope", "--estimator", "oracle", "--episodes", "1"], tmp_path / "run")


@pytest.mark.sim
def test_startup_and_workers_time_real_runs(tmp_path: Path) -> None:
    s = bench.startup("OpenDrawer-v2", "oracle", workers=1, repeats=1, warm_episodes=3, root=tmp_path)
    assert 0 < s["first_record_s"] < s["one_episode_run_s"] and 0 < s["warm_episode_s"] < s["one_episode_run_s"]
    assert s["ratio"] == pytest.approx(s["one_episode_run_s"] / s["warm_episode_s"])
    w = bench.workers_speedup("OpenDrawer-v2", "oracle", episodes=4, counts=(1, 2), root=tmp_path)
    one, two = w["runs"]
    assert (one["workers"], two["workers"]) == (1, 2) and one["speedup_included"] == 1.0
    assert one["records_identical"] and two["records_identical"]  # the same seeds, the same records
    assert two["speedup_included"] == pytest.approx(one["included_s"] / two["included_s"])
    assert list(tmp_path.iterdir()) == []  # the runs' directories are gone
