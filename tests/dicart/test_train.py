from pathlib import Path

import pytest
import torch

from dicart.data import GenConfig, generate
from dicart.train import CheckpointError, TrainConfig, load_checkpoint, train


def test_training_runs_resumes_and_checkpoints_load_safely(tmp_path: Path) -> None:
    data = tmp_path / "data"
    generate(GenConfig("laptop", "val", samples=8, shard_size=8, n_points=128), data, workers=1)
    config = TrainConfig("laptop", epochs=1, batch=4, val_samples=4, val_reverse_steps=3)
    out = tmp_path / "run"
    model = train(config, data, data, out, log=lambda _: None)
    assert (out / "log.jsonl").read_text().count("\n") == 1
    train(
        TrainConfig("laptop", epochs=2, batch=4, val_samples=4, val_reverse_steps=3),
        data,
        data,
        out,
        log=lambda _: None,
    )
    assert (out / "log.jsonl").read_text().count("\n") == 2  # resumed at epoch 1, epoch 0 not redone
    net, cfg, _ = load_checkpoint(model)
    assert cfg.category == "laptop" and net.config.n_parts == 2
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a usable DICArt checkpoint"):
        load_checkpoint(bad)
    evil = tmp_path / "evil.pt"
    torch.save({"state_dict": {}, "config": "{}", "payload": object()}, evil)  # arbitrary objects need unpickling
    with pytest.raises(CheckpointError):
        load_checkpoint(evil)
    with pytest.raises(CheckpointError, match="another configuration"):
        train(
            TrainConfig("laptop", epochs=3, batch=8, val_samples=4, val_reverse_steps=3),
            data,
            data,
            out,
            log=lambda _: None,
        )


def test_estimator_is_kinematically_consistent_with_coupling(tmp_path: Path) -> None:
    import numpy as np

    from dicart.estimator import DICArtEstimator, mean_rotation
    from harness.contract import Goal, Observation
    from harness.estimator import EstimatorError, make_estimator
    from harness.geometry import axis_angle_matrix

    data = tmp_path / "data"
    generate(GenConfig("laptop", "val", samples=4, shard_size=4, n_points=128), data, workers=1)
    model = train(
        TrainConfig("laptop", epochs=1, batch=4, val_samples=2, val_reverse_steps=2),
        data,
        data,
        tmp_path / "run",
        log=lambda _: None,
    )
    rng = np.random.default_rng(0)
    obs = Observation(
        np.ones((4, 4), np.float32),
        np.ones((4, 4), bool),
        np.eye(3),
        np.eye(4),
        "laptop",
        Goal("lid", 1.9),
        (rng.normal(size=(128, 3)) * 0.1 + [0, 0, 1]).astype(np.float32),
    )
    est = make_estimator(f"dicart:checkpoint={model},steps=5,hypotheses=2")
    assert isinstance(est, DICArtEstimator)
    est.reset(1)
    a = est.estimate(obs)
    est.reset(1)
    assert est.estimate(obs).to_dict()["parts"] == a.to_dict()["parts"]  # seeded
    base, lid, joint = a.parts[0], a.parts[1], a.joints[0]
    # coupling on: the lid is the base rotated about the estimated axis by the estimated state
    expected = axis_angle_matrix(joint.axis, joint.state) @ base.pose[:3, :3]
    np.testing.assert_allclose(lid.pose[:3, :3], expected, atol=1e-6)
    off = DICArtEstimator(checkpoint=str(model), steps=5, coupling="off")
    assert not np.allclose(off.estimate(obs).parts[1].pose, lid.pose)
    r = np.stack([axis_angle_matrix([0, 0, 1], x) for x in (0.1, -0.1)])
    np.testing.assert_allclose(mean_rotation(r), np.eye(3), atol=1e-9)
    with pytest.raises(EstimatorError, match="is a 'laptop' model"):
        DICArtEstimator(checkpoint=str(model)).estimate(
            Observation(
                obs.depth, obs.mask, obs.intrinsics, obs.extrinsics, "drawer", Goal("drawer_0", 0.15), obs.points
            )
        )
    with pytest.raises(EstimatorError, match="reverse must be"):
        DICArtEstimator(reverse="sideways")
