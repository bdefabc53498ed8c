"""One DICArt model for every layout of a category: padded samples, masked losses, the presence
head, the child count the estimator reads, and starting from a fixed-layout checkpoint."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from dicart.checkpoint import NetConfig, TrainConfig
from dicart.data import pad_parts, uniform_layout
from dicart.errors import CheckpointError, ConfigError, DataError
from dicart.estimator import DICArtEstimator
from dicart.model import DICArtNet, child_count, kin_loss, load_network, warm_start
from dicart.model.network import PRESENCE_POINTS
from dicart.trainer import train
from harness.contract import Goal, Observation
from tasks.kits import DRAWER
from tests.dicart.synthetic import write_dataset

pytestmark = pytest.mark.unit

TINY: dict[str, Any] = {"epochs": 1, "batch": 4, "val_samples": 8, "val_reverse_steps": 2}


def _arrays(n: int, p: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    poses = np.tile(np.eye(4, dtype=np.float32), (n, p, 1, 1))
    poses[:, :, :3, 3] = rng.normal(size=(n, p, 3))
    return {
        "points": rng.normal(size=(n, 8, 3)).astype(np.float32),
        "poses": poses,
        "extents": rng.random((n, p, 3)).astype(np.float32),
        "axes": rng.normal(size=(n, p - 1, 3)).astype(np.float32),
        "pivots": rng.normal(size=(n, p - 1, 3)).astype(np.float32),
        "states": rng.random((n, p - 1)).astype(np.float32),
    }


def test_padding_keeps_the_given_parts_and_marks_the_missing_slots() -> None:
    rng = np.random.default_rng(0)
    d = _arrays(3, 3, rng)
    out = pad_parts(d, 5)
    assert out["present"].tolist() == [[True, True, True, False, False]] * 3
    np.testing.assert_array_equal(out["poses"][:, :3], d["poses"])
    np.testing.assert_array_equal(out["poses"][:, 3], d["poses"][:, 0])  # a missing slot sits at the root
    assert out["axes"].shape == (3, 4, 3) and not out["axes"][:, 2:].any() and not out["states"][:, 2:].any()
    assert not out["extents"][:, 3:].any()
    with pytest.raises(DataError, match="5-part samples do not fit a 3-part layout"):
        pad_parts(_arrays(1, 5, rng), 3)
    # one fixed layout: slots missing everywhere are dropped ...
    same = uniform_layout(out, "here")
    assert same["poses"].shape == (3, 3, 4, 4) and same["axes"].shape == (3, 2, 3) and same["present"].all()
    # ... and samples of several layouts are refused, saying why
    mixed = dict(out, present=out["present"].copy())
    mixed["present"][0, 2] = False
    with pytest.raises(DataError, match=r"here: samples of several layouts \(\[1, 2\] children\); this needs a slots"):
        uniform_layout(mixed, "here")


def _prediction(b: int, j: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
    def unit(*shape: int) -> torch.Tensor:
        return torch.nn.functional.normalize(torch.randn(*shape, generator=gen), dim=-1)

    return {
        "axis": unit(b, j, 3),
        "pivot": torch.randn(b, j, 3, generator=gen),
        "motion": unit(b, j, 3),
        "rest_dir": unit(b, j, 3),
        "rest_offset": torch.randn(b, j, 3, generator=gen),
        "slide": torch.randn(b, j, generator=gen),
        "extents": torch.rand(b, j + 1, 3, generator=gen),
    }


@pytest.mark.parametrize("kind", ["prismatic", "revolute"])
def test_a_missing_child_never_reaches_the_kinematic_loss(kind: str) -> None:
    gen = torch.Generator().manual_seed(0)
    b, j = 6, 4
    pred = _prediction(b, j, gen)
    batch = {k: v.clone() for k, v in _prediction(b, j, gen).items()}
    present = torch.ones(b, j + 1)
    present[:, 3:] = 0.0
    present[0, 2] = 0.0
    batch["rot"] = torch.eye(3).expand(b, j + 1, 3, 3).double()
    base = kin_loss(pred, batch, kind, present=present)
    junk = {k: v.clone() for k, v in batch.items()}
    for key in ("axis", "pivot", "motion", "rest_dir", "rest_offset"):
        junk[key][present[:, 1:] == 0] = 100.0
    junk["slide"][present[:, 1:] == 0] = -50.0
    junk["extents"][present == 0] = 9.0
    assert kin_loss(pred, junk, kind, present=present).item() == pytest.approx(base.item(), rel=1e-6)
    # an independent computation of the same loss, joint by joint
    jm = present[:, 1:] > 0

    def mean_over(err: torch.Tensor, mask: torch.Tensor) -> float:
        return float(err[mask].mean())

    want = (
        mean_over((pred["axis"] - batch["axis"]).norm(dim=-1), jm)
        + mean_over((pred["pivot"] - batch["pivot"]).abs().mean(-1), jm)
        + mean_over((pred["rest_offset"] - batch["rest_offset"]).abs().mean(-1), jm)
        + mean_over((pred["extents"] - batch["extents"]).abs().mean(-1), present > 0)
    )
    if kind == "revolute":
        want += mean_over((pred["motion"] - batch["motion"]).norm(dim=-1), jm)
        want += mean_over((pred["rest_dir"] - batch["rest_dir"]).norm(dim=-1), jm)
    else:
        want += mean_over((pred["slide"] - batch["slide"]).abs(), jm)
    assert base.item() == pytest.approx(want, rel=1e-5)
    # a fixed-layout network (no mask) scores every joint
    assert kin_loss(pred, junk, kind).item() > 10 * base.item()


def test_a_child_is_present_when_enough_points_are_confidently_its_own(monkeypatch: pytest.MonkeyPatch) -> None:
    net = DICArtNet(NetConfig(bins=16, n_parts=5, width=32, point_width=32, heads=2, layers=1, slots=True), 10)
    logits = torch.zeros(1, 100, 5)
    logits[0, :, 0] = 10.0  # every point the body's ...
    logits[0, :PRESENCE_POINTS, 0], logits[0, :PRESENCE_POINTS, 1] = 0.0, 10.0  # ... but enough for drawer_0
    logits[0, 50 : 50 + PRESENCE_POINTS - 1, 0], logits[0, 50 : 50 + PRESENCE_POINTS - 1, 2] = 0.0, 10.0  # one short
    monkeypatch.setattr(net, "segment", lambda f: logits)
    p = net.presence(torch.zeros(1, 100, 32))
    assert p[0, 0] > 0.99 and p[0, 1] < 0.01 and p[0, 2:].max() < 0.01
    assert child_count(p[0].numpy(), DRAWER.child_counts) == 1
    with pytest.raises(ConfigError, match="only a slots network"):
        DICArtNet(NetConfig(bins=16, n_parts=4, width=32, point_width=32, heads=2, layers=1), 10).segment(
            torch.zeros(1, 4, 32)
        )


def test_the_child_count_is_the_most_likely_prefix() -> None:
    """Against the likelihood of every layout written out as a product of Bernoulli terms."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        p = rng.random(4)
        counts = sorted(rng.choice([1, 2, 3, 4], size=rng.integers(1, 5), replace=False).tolist())
        like = {k: math.prod(p[i] if i < k else 1 - p[i] for i in range(4)) for k in counts}
        assert child_count(p, counts) == max(like, key=lambda k: like[k])
    assert child_count(np.array([0.9, 0.6, 0.4, 0.1]), range(1, 5)) == 2
    assert child_count(np.array([0.1, 0.1, 0.1, 0.1]), [1, 2, 3, 4]) == 1  # at least the category's minimum
    # a confident missing slot in the middle does not end the prefix when later ones are surer
    assert child_count(np.array([0.99, 0.45, 0.99, 0.01]), range(1, 5)) == 3


def test_a_fixed_layout_checkpoint_starts_a_slots_network() -> None:
    torch.manual_seed(0)
    small = DICArtNet(NetConfig(bins=16, n_parts=4, width=32, point_width=32, heads=2, layers=1), 10)
    torch.manual_seed(1)
    big = DICArtNet(NetConfig(bins=16, n_parts=5, width=32, point_width=32, heads=2, layers=1, slots=True), 10)
    fresh_seg = big.seg.weight.clone()  # type: ignore[union-attr]
    warm_start(big, small)
    pts, normals = torch.randn(2, 64, 3), torch.nn.functional.normalize(torch.randn(2, 64, 3), dim=-1)
    with torch.no_grad():
        _, g_small = small.encode(pts, normals)
        _, g_big = big.encode(pts, normals)
        ks, kb = small.kinematics(g_small), big.kinematics(g_big)
    torch.testing.assert_close(g_big, g_small)
    for key in ("axis", "pivot", "rest_offset", "slide"):
        torch.testing.assert_close(kb[key][:, :3], ks[key])
        torch.testing.assert_close(kb[key][:, 3], ks[key][:, 2])  # the new slot starts as the last drawer
    torch.testing.assert_close(kb["extents"][:, :4], ks["extents"])
    torch.testing.assert_close(kb["rot6"], ks["rot6"])
    torch.testing.assert_close(big.pos_embed[:, 18:24], small.pos_embed[:, 18:24])
    torch.testing.assert_close(big.pos_embed[:, 24:], small.pos_embed[:, 18:24])
    torch.testing.assert_close(big.seg.weight, fresh_seg)  # type: ignore[union-attr]
    wider = DICArtNet(NetConfig(bins=16, n_parts=5, width=64, point_width=32, heads=2, layers=1, slots=True), 10)
    with pytest.raises(CheckpointError, match="other sizes"):
        warm_start(wider, small)


@pytest.fixture(scope="module")
def mixed_drawers(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Twelve synthetic drawers of 1 to 4 drawers, padded with a present mask."""
    return write_dataset(tmp_path_factory.mktemp("mixed"), "drawer", 12, children=(1, 2, 3, 4))


def test_a_slots_model_trains_on_mixed_layouts_and_reports_the_layout_it_reads(
    mixed_drawers: Path, synthetic_drawer: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with pytest.raises(DataError, match=r"several layouts.*slots model"):
        train(TrainConfig("drawer", **TINY), mixed_drawers, mixed_drawers, tmp_path / "fixed", log=lambda _: None)
    fixed = train(
        TrainConfig("drawer", **TINY), synthetic_drawer, synthetic_drawer, tmp_path / "fixed", log=lambda _: None
    )
    messages: list[str] = []
    config = TrainConfig("drawer", **TINY, slots=True, init=str(fixed))
    path = train(config, [mixed_drawers, synthetic_drawer], mixed_drawers, tmp_path / "slots", log=messages.append)
    assert messages[0] == f"starting from the weights of {fixed}"
    entry = json.loads(messages[-1])
    assert 0.0 <= entry["layout_acc"] <= 1.0 and 0.0 <= entry["seg_acc"] <= 1.0
    assert {f"trans_m_{p}" for p in range(5)} <= set(entry)  # every slot has samples with it
    net, ckpt = load_network(path, "drawer")
    assert net.config.n_parts == 5 and net.config.slots and ckpt.train.init == str(fixed)
    about = json.loads(ckpt.extra["data"])
    assert len(about["dataset"]) == 2  # both training datasets recorded, and the weights it started from
    assert about["init_sha256"] == hashlib.sha256(fixed.read_bytes()).hexdigest()
    # the estimator reports the children the presence head reads, in the category's order
    est = DICArtEstimator(checkpoint=str(path), steps=3)
    loaded = est._model(DRAWER)
    monkeypatch.setattr(loaded.net, "presence", lambda f: torch.tensor([[0.99, 0.97, 0.02, 0.01]]).expand(len(f), -1))
    rng = np.random.default_rng(0)
    points = (rng.normal(size=(128, 3)) * 0.1 + [0, 0, 1]).astype(np.float32)
    obs = Observation(
        np.ones((4, 4), np.float32),
        np.ones((4, 4), bool),
        np.eye(3),
        np.eye(4),
        "drawer",
        Goal("drawer_0", 0.1),
        points,
    )
    est.reset(0)
    out = est.estimate(obs)
    assert [p.name for p in out.parts] == ["body", "drawer_0", "drawer_1"]
    assert [j.child for j in out.joints] == ["drawer_0", "drawer_1"]
    assert out.diagnostics["presence"] == pytest.approx([0.99, 0.97, 0.02, 0.01])
    assert out.parts[2].extents.shape == (3,) and len(out.parts) == 3
