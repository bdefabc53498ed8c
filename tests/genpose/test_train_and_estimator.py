"""The twin's training (resumable, the DICArt part frozen) and its estimator (a plugin through
the registry) on DICArt's synthetic data and tiny checkpoint: small networks, a few steps."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.genpose.estimator import GenPoseEstimator
from baselines.genpose.train import GenPoseCheckpointError, GenPoseTrainConfig, load_checkpoint, train
from dicart.model import load_network
from harness.contract.estimator import EstimatorError
from tests.plugin_checks import check_upright, laptop_observation, seeded_estimate

pytestmark = pytest.mark.unit


class _Stop(Exception):
    pass


def _config(dicart: Path, **kw: object) -> GenPoseTrainConfig:
    base = GenPoseTrainConfig("laptop", str(dicart), epochs=2, batch=4, width=16, layers=1, heads=2, val_samples=2)
    return dataclasses.replace(base, val_steps=2, **kw)  # type: ignore[arg-type]


def test_an_interrupted_run_resumes_to_the_same_weights_and_dicart_stays_frozen(
    tmp_path: Path, synthetic_laptop: Path, tiny_laptop_model: Path
) -> None:
    config = _config(tiny_laptop_model)
    whole = train(config, [synthetic_laptop], [synthetic_laptop], tmp_path / "whole")

    def stop_after_first(row: dict[str, object]) -> None:
        if row["epoch"] == 1:
            raise _Stop

    with pytest.raises(_Stop):
        train(config, [synthetic_laptop], [synthetic_laptop], tmp_path / "cut", on_epoch=stop_after_first)
    resumed = train(config, [synthetic_laptop], [synthetic_laptop], tmp_path / "cut")
    a, b = load_checkpoint(whole)[0].state_dict(), load_checkpoint(resumed)[0].state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    log = [json.loads(line) for line in (tmp_path / "cut" / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [1, 2] and all(np.isfinite(r["loss"]) for r in log)
    source = load_network(tiny_laptop_model)[0].state_dict()
    shared = {k.removeprefix("dicart."): v for k, v in a.items() if k.startswith("dicart.")}
    assert shared.keys() == source.keys() and all(torch.equal(shared[k], source[k]) for k in source)
    with pytest.raises(GenPoseCheckpointError, match="trained with"):  # another configuration cannot resume it
        train(_config(tiny_laptop_model, epochs=3), [synthetic_laptop], [synthetic_laptop], tmp_path / "cut")


def test_checkpoints_are_checked_before_use(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(GenPoseCheckpointError, match="not a readable checkpoint"):
        load_checkpoint(bad)
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(GenPoseCheckpointError, match="not a checkpoint of the continuous twin"):
        load_checkpoint(tmp_path / "other.pt")
    with pytest.raises(EstimatorError, match="no checkpoint"):
        GenPoseEstimator(checkpoint=str(tmp_path / "missing.pt")).prepare("laptop")
    for bad_options in ({"sampler": "ddim"}, {"samples": 0}, {"keep": 0.0}, {"coupling": "maybe"}, {"samples": 65}):
        with pytest.raises(EstimatorError):
            GenPoseEstimator(**bad_options)  # type: ignore[arg-type]


def test_the_plugin_estimates_through_the_registry(
    tmp_path: Path, synthetic_laptop: Path, tiny_laptop_model: Path
) -> None:
    model = train(_config(tiny_laptop_model, epochs=1), [synthetic_laptop], [synthetic_laptop], tmp_path / "m")
    obs = laptop_observation()
    for sampler in ("ode", "sde"):
        est, first = seeded_estimate(f"genpose:sampler={sampler},checkpoint={model},samples=5,steps=3,seed=3", obs)
        assert first.diagnostics["kept"] == 3
        est.reset(8)
        assert not np.array_equal(est.estimate(obs).parts[0].pose, first.parts[0].pose)  # another episode draws anew
    check_upright(f"genpose:checkpoint={model},samples=5,steps=3,seed=3", obs)
    with pytest.raises(EstimatorError, match="'laptop' model"):
        GenPoseEstimator(checkpoint=str(model)).prepare("drawer")
    empty = dataclasses.replace(obs, points=np.zeros((0, 3)))
    with pytest.raises(EstimatorError, match="empty point cloud"):
        GenPoseEstimator(checkpoint=str(model)).estimate(empty)


def test_the_sampling_denoiser_is_the_network_s(
    tmp_path: Path, synthetic_laptop: Path, tiny_laptop_model: Path
) -> None:
    """The cached path (one cloud's keys and values for every candidate) computes net.denoise."""
    model = train(_config(tiny_laptop_model, epochs=1), [synthetic_laptop], [synthetic_laptop], tmp_path / "m")
    net = load_checkpoint(model)[0]
    gen = torch.Generator().manual_seed(0)
    points = torch.randn(1, 64, 3, generator=gen) * 0.1
    normals = torch.nn.functional.normalize(torch.randn(1, 64, 3, generator=gen), dim=-1)
    memory, g = net.condition(points, normals)
    x = torch.randn(5, net.n_parts, 9, generator=gen)
    sigma = torch.tensor([3.0, 1.0, 0.3, 0.05, 0.002])
    with torch.no_grad():
        want = net.denoise(x, sigma, memory.expand(5, -1, -1), g.expand(5, -1))
    torch.testing.assert_close(net.sampling_denoiser(memory, g)(x, sigma), want, rtol=1e-5, atol=1e-6)
