import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dicart.data import GenConfig, generate
from dicart.train import CheckpointError, TrainConfig, load_checkpoint, train


def test_training_runs_resumes_and_checkpoints_load_safely(tmp_path: Path) -> None:
    data = tmp_path / "data"
    generate(GenConfig("laptop", "val", samples=8, shard_size=8, n_points=128), data, workers=1)
    config = TrainConfig("laptop", epochs=2, batch=4, val_samples=4, val_reverse_steps=3)
    out = tmp_path / "run"

    def killed(message: str) -> None:
        raise KeyboardInterrupt  # a kill right after the first epoch was saved

    with pytest.raises(KeyboardInterrupt):
        train(config, data, data, out, log=killed)
    assert (out / "log.jsonl").read_text().count("\n") == 1
    messages: list[str] = []
    model = train(config, data, data, out, log=messages.append)
    assert messages[0] == "resuming from epoch 1"
    epochs = [json.loads(line)["epoch"] for line in (out / "log.jsonl").read_text().splitlines()]
    assert epochs == [0, 1]  # resumed at epoch 1, epoch 0 not redone
    assert (out / "curves.png").stat().st_size > 0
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


def test_estimator_is_kinematically_consistent_with_coupling(tiny_laptop_model: Path) -> None:
    import numpy as np

    from dicart.estimator import DICArtEstimator, mean_rotation
    from harness.contract import Goal, Observation
    from harness.estimator import EstimatorError, make_estimator
    from harness.geometry import axis_angle_matrix

    model = tiny_laptop_model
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


def test_augmentation_turns_points_and_targets_together(tiny_laptop_data: Path) -> None:
    import numpy as np

    from dicart.data import load_dataset
    from dicart.kinematics import couple
    from dicart.tokenizer import PoseTokenizer
    from dicart.train import augment, prepare
    from harness.geometry import make_pose
    from harness.metrics import rotation_error_deg

    tok = PoseTokenizer()
    raw = load_dataset(tiny_laptop_data)
    before = prepare(raw, "laptop", tok)
    after = augment(before, tok, 15.0, np.random.default_rng(0))
    for i in range(len(raw["points"])):
        turn = rotation_error_deg(after["rot"][i, 0].numpy(), before["rot"][i, 0].numpy())
        assert 0 < turn <= 15.0 + 1e-6
        # the turned targets still describe the turned object: coupling rebuilds the lid exactly
        t_base = make_pose(after["rot"][i, 0].numpy(), after["trans"][i, 0].numpy())
        u = after["rot"][i, 0].numpy() @ after["axis"][i, 0].numpy().astype(np.float64)
        np.testing.assert_allclose(u, after["axis_cam"][i, 0].numpy(), atol=1e-5)
        lid = couple(
            t_base,
            "revolute",
            u,
            after["pivot"][i, 0].numpy().astype(np.float64),
            float(raw["states"][i, 0]),
            after["rest_offset"][i, 0].numpy().astype(np.float64),
        )
        np.testing.assert_allclose(lid[:3, :3], after["rot"][i, 1].numpy(), atol=1e-5)
        np.testing.assert_allclose(lid[:3, 3], after["trans"][i, 1].numpy(), atol=1e-5)
        # points turned about the centroid (which stays at the origin), tokens re-encoded
        np.testing.assert_allclose(after["points"][i].numpy().mean(0), 0.0, atol=1e-6)
        rot, trans = tok.decode(after["tokens"][i].numpy())
        assert rotation_error_deg(rot[0], after["rot"][i, 0].numpy()) < 1.0
        assert np.abs(trans - after["trans"][i].numpy()).max() < tok.trans_range / tok.bins


def test_direction_loss_leads_away_from_the_antipode_of_an_axis_aligned_target() -> None:
    from dicart.train import _dir

    target = torch.tensor([[1.0, 0.0, 0.0]])
    raw = torch.tensor([[-1.0, 0.05, 0.0]], requires_grad=True)
    opt = torch.optim.Adam([raw], lr=0.02)
    for _ in range(300):
        loss = _dir(torch.nn.functional.normalize(raw, dim=-1), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.02  # an L1 distance stays at the antipode (a local minimum on the sphere)


def test_auxiliary_rotation_loss_is_the_distance_of_the_parents_first_two_columns() -> None:
    from scipy.spatial.transform import Rotation

    from dicart.train import kin_loss

    rng = np.random.default_rng(3)
    b, j, p = 5, 3, 4
    rot = torch.tensor(Rotation.random(b * p, random_state=4).as_matrix().reshape(b, p, 3, 3))
    keys = {"axis": (b, j, 3), "pivot": (b, j, 3), "rest_offset": (b, j, 3), "extents": (b, p, 3), "slide": (b, j)}
    pred = {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()}
    batch = {k: torch.tensor(rng.normal(size=s), dtype=torch.float32) for k, s in keys.items()} | {"rot": rot}
    base = kin_loss(pred, batch, "prismatic", 0.5)
    pred["rot6"] = torch.tensor(rng.normal(size=(b, 6)), dtype=torch.float32)
    cols = np.concatenate([rot[:, 0, :, 0].numpy(), rot[:, 0, :, 1].numpy()], axis=1)
    expected = 0.5 * np.linalg.norm(pred["rot6"].numpy() - cols, axis=1).mean()
    assert float(kin_loss(pred, batch, "prismatic", 0.5) - base) == pytest.approx(expected, rel=1e-5)


def test_the_shipped_laptop_recipe_trains_without_normals(tiny_laptop_data: Path, tmp_path: Path) -> None:
    """Coordinates only, no moments, no auxiliary rotation head (the laptop checkpoint's options):
    the normals are neither computed nor needed."""
    from dicart.data import load_dataset
    from dicart.tokenizer import PoseTokenizer
    from dicart.train import augment, prepare

    raw = load_dataset(tiny_laptop_data)
    batch = prepare(raw, "laptop", PoseTokenizer(), normals=False)
    assert "normals" not in batch and "normals" not in augment(batch, PoseTokenizer(), 5.0, np.random.default_rng(0))
    config = TrainConfig(
        "laptop", epochs=1, batch=4, val_samples=2, val_reverse_steps=2, normals=False, moments=False, rot_weight=0.0
    )
    net, saved, _ = load_checkpoint(train(config, tiny_laptop_data, tiny_laptop_data, tmp_path, log=lambda _: None))
    assert saved == config and not (net.config.normals or net.config.moments or net.config.rot_head)
