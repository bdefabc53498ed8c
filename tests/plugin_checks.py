"""Checks every estimator plugin's tests share: a synthetic laptop observation, and an
estimator built from its spec through the registry whose seeded estimates repeat."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract import ESTIMATORS, ArticulationEstimate, Estimator, EstimatorError, Goal, Observation, parse_spec
from tests.dicart.synthetic import sample


def laptop_observation(seed: int = 9, points: int = 256) -> Observation:
    """A laptop's synthetic cloud as an observation (a blank 4 x 4 depth image beside it)."""
    s = sample("laptop", np.random.default_rng(seed), points)
    return Observation(
        np.ones((4, 4), np.float32),
        np.ones((4, 4), bool),
        np.eye(3),
        s["extrinsics"],
        "laptop",
        Goal("lid", 1.9),
        s["points"],
    )


def seeded_estimate(spec: str, obs: Observation, seed: int = 7) -> tuple[Estimator, ArticulationEstimate]:
    """The estimator of ``spec`` (through the registry) and its estimate of ``obs`` after
    ``reset(seed)``, checked to be a laptop estimate that a second ``reset(seed)`` repeats."""
    name, options = parse_spec(spec)
    est = ESTIMATORS.get(name)(**options)
    est.prepare(obs.category)
    est.reset(seed)
    first = est.estimate(obs)
    est.reset(seed)
    again = est.estimate(obs)
    assert isinstance(first, ArticulationEstimate) and [p.name for p in first.parts] == ["base", "lid"]
    assert first.joints[0].type == "revolute"
    for a, b in zip(first.parts, again.parts, strict=True):
        np.testing.assert_array_equal(a.pose, b.pose)  # seeded: the same estimate
    return est, first


def check_upright(spec: str, obs: Observation) -> None:
    """By default the estimate of ``spec`` stands upright (the root's z along the world's up) with
    the positions of its ``upright=false`` estimate; a flag that is not true/false is refused."""
    _, level = seeded_estimate(spec, obs)
    _, raw = seeded_estimate(f"{spec},upright=false", obs)
    np.testing.assert_allclose(level.parts[0].pose[:3, 2], obs.up, atol=1e-9)
    for a, b in zip(level.parts, raw.parts, strict=True):
        np.testing.assert_array_equal(a.pose[:3, 3], b.pose[:3, 3])
    tilt = np.degrees(np.arccos(np.clip(raw.parts[0].pose[:3, 2] @ obs.up, -1.0, 1.0)))
    assert level.diagnostics["leveled_deg"] == pytest.approx(tilt, abs=1e-6)
    assert "leveled_deg" not in raw.diagnostics
    name, options = parse_spec(spec)
    with pytest.raises(EstimatorError, match="upright must be true or false"):
        ESTIMATORS.get(name)(**options, upright=1)
