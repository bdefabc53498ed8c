"""``apeloop curve``: a grid of an estimator's options, each point a run on the same seeds, and
the points' statistics checked against an independent computation."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from harness.contract.registry import RegistryError, parse_spec
from harness.eval import curve, runner
from harness.eval.config import EvalConfig
from harness.eval.records import EpisodeRecord
from harness.eval.rundir import load_run
from harness.metrics.pose import ArticulationErrors, JointErrors, PartErrors
from tasks.kits import DRAWER

pytestmark = pytest.mark.unit


def _record(seed: int, level: float) -> EpisodeRecord:
    """An episode whose errors grow with the point's ``level`` and whose estimate takes ``level`` / 100 s;
    seed 3 has no estimate (an estimator failure)."""
    timing = {"estimate_s": level / 100, "policy_s": 0.01, "sim_s": 0.2, "episode_s": 0.2 + level / 100}
    if seed % 10 == 3:
        return EpisodeRecord(seed, False, "estimator_failure", "boom", timing, target_part="drawer_0")
    rot = level * (1 + seed % 5)
    errors = ArticulationErrors(
        {"body": PartErrors(0.1, 0.001), "drawer_0": PartErrors(rot, rot / 1000)},
        {"drawer_0": JointErrors(1.0, None, 0.01)},
    )
    success = rot < 12
    return EpisodeRecord(
        seed, success, None if success else "slipped", None, timing, target_part="drawer_0", errors=errors
    )


@pytest.fixture
def fake_eval(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """``run_eval`` records :func:`_record` at the spec's ``level``; returns the specs it ran
    episodes of."""
    ran: list[str] = []

    def records(config: EvalConfig, seeds: list[int], *args: Any, **kwargs: Any) -> Iterator[EpisodeRecord]:
        if seeds:
            ran.append(config.estimator)
        level = float(parse_spec(config.estimator)[1]["rot_deg"])
        yield from (_record(s, level) for s in seeds)

    monkeypatch.setattr(runner, "_records", records)
    monkeypatch.setattr(runner, "make_policy", lambda spec: None)
    monkeypatch.setattr(runner, "task_class", lambda task: SimpleNamespace(category=DRAWER))
    return ran


def test_vary_makes_the_grid_and_the_specs() -> None:
    axes = curve.parse_vary(["steps=5,10", "hypotheses=1,4"])
    assert axes == [("steps", [5, 10]), ("hypotheses", [1, 4])]
    points = curve.grid(axes)
    assert points == [
        {"steps": 5, "hypotheses": 1},
        {"steps": 5, "hypotheses": 4},
        {"steps": 10, "hypotheses": 1},
        {"steps": 10, "hypotheses": 4},
    ]
    assert curve.point_name(points[1]) == "steps-5_hypotheses-4"
    # the point's options override the spec's own, and the spec's other options stay
    assert curve.point_spec("dicart:steps=100,reverse=flow", {"steps": 10}) == "dicart:steps=10,reverse=flow"
    assert curve.point_spec("oracle", {}) == "oracle"


@pytest.mark.parametrize("bad", ["steps", "steps=", "=1,2", "steps=1"])
def test_a_malformed_vary_is_a_clear_error(bad: str) -> None:
    if bad == "steps=1":
        with pytest.raises(RegistryError, match="given twice"):
            curve.parse_vary([bad, bad])
        return
    with pytest.raises(RegistryError, match="OPTION=V1,V2"):
        curve.parse_vary([bad])


def test_points_agree_with_an_independent_computation(tmp_path: Path, fake_eval: list[str]) -> None:
    axes = [("rot_deg", [1.0, 2.0, 4.0])]
    result = curve.run_curve(
        "OpenDrawer-v2", "noisy-oracle:trans_m=0", axes, tmp_path, episodes=20, reference={"rot_deg": 1.0}
    )
    assert fake_eval == [f"noisy-oracle:trans_m=0,rot_deg={v}" for v in (1.0, 2.0, 4.0)]
    assert list(result["points"]) == ["rot_deg-1.0", "rot_deg-2.0", "rot_deg-4.0"]
    for level in (1.0, 2.0, 4.0):
        p = result["points"][f"rot_deg-{level}"]
        run = load_run(tmp_path / "OpenDrawer-v2" / f"rot_deg-{level}")
        recs = [_record(r.seed, level) for r in run.records]  # the same seeds, computed again
        rots = np.array([r.errors.parts["drawer_0"].rotation_error_deg for r in recs if r.errors is not None])
        assert p["episodes"] == 20 and p["successes"] == sum(r.success for r in recs)
        assert p["rot_deg"]["failed"] == 2  # the two seeds without an estimate are counted, not averaged
        assert p["rot_deg"]["mean"]["value"] == pytest.approx(rots.mean())
        assert p["rot_deg"]["median"]["value"] == pytest.approx(np.median(rots))
        assert p["trans_m"]["mean"]["value"] == pytest.approx(rots.mean() / 1000)
        lo, hi = p["rot_deg"]["mean"]["ci95"]
        assert lo < rots.mean() < hi and hi - lo < rots.max() - rots.min()
        assert p["estimate_s"] == pytest.approx(level / 100)
        assert p["episode_share"] == pytest.approx((level / 100) / (0.2 + level / 100))
    inside = {n: p["within_reference"] for n, p in result["points"].items()}
    assert inside["rot_deg-1.0"] == {"success": True, "rot_deg": True, "trans_m": True}
    assert inside["rot_deg-4.0"]["rot_deg"] is False and inside["rot_deg-4.0"]["success"] is False
    on_disk = json.loads((tmp_path / "curve.json").read_text())["OpenDrawer-v2"]
    assert on_disk["points"].keys() == result["points"].keys() and on_disk["reference"] == "rot_deg-1.0"
    table = curve.to_markdown("OpenDrawer-v2", result)
    assert "| rot_deg-4.0 |" in table and "no: success, rot_deg" in table
    assert curve.plot({"OpenDrawer-v2": result}, tmp_path / "curve.png").stat().st_size > 0


def test_a_curve_resumes_its_points(tmp_path: Path, fake_eval: list[str]) -> None:
    axes = [("rot_deg", [1.0, 2.0])]
    curve.run_curve("OpenDrawer-v2", "noisy-oracle", axes, tmp_path, episodes=6)
    first = (tmp_path / "OpenDrawer-v2" / "rot_deg-2.0" / "episodes.jsonl").read_text()
    fake_eval.clear()
    curve.run_curve("OpenDrawer-v2", "noisy-oracle", axes, tmp_path, episodes=6)
    assert fake_eval == []  # nothing ran again
    assert (tmp_path / "OpenDrawer-v2" / "rot_deg-2.0" / "episodes.jsonl").read_text() == first


def test_bootstrap_interval_of_the_mean_covers_it() -> None:
    from harness.metrics.stats import bootstrap_ci

    v = np.random.default_rng(1).normal(2.0, 1.0, 400)
    lo, hi = bootstrap_ci(v)
    se = v.std(ddof=1) / math.sqrt(len(v))
    assert lo == pytest.approx(v.mean() - 1.96 * se, abs=0.05) and hi == pytest.approx(v.mean() + 1.96 * se, abs=0.05)
    lo, hi = bootstrap_ci(v, np.median)
    assert lo < np.median(v) < hi
    assert all(math.isnan(x) for x in bootstrap_ci([]))
