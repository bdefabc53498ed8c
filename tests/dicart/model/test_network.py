"""The network's point features against direct computations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dicart.checkpoint import NetConfig
from dicart.errors import ConfigError
from dicart.model.network import MOMENT_SCALE, DICArtNet, point_moments, point_normals

pytestmark = pytest.mark.unit

PLAIN = {"normals": False, "moments": False, "rot_head": False}  # the laptop checkpoint's network


def test_normals_of_a_tilted_plane_face_the_camera() -> None:
    rng = np.random.default_rng(0)
    n_true = np.array([0.2, -0.3, -1.0])
    n_true /= np.linalg.norm(n_true)  # facing the camera at the origin (the plane lies at z ~ 1)
    u = np.cross(n_true, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n_true, u)
    pts = np.array([0, 0, 1.0]) + rng.uniform(-0.2, 0.2, (512, 1)) * u + rng.uniform(-0.2, 0.2, (512, 1)) * v
    n = point_normals(torch.tensor(pts[None], dtype=torch.float32))[0].numpy()
    assert np.degrees(np.arccos(np.clip(n @ n_true, -1, 1))).max() < 0.1


def test_a_network_with_normals_refuses_points_alone() -> None:
    net = DICArtNet(NetConfig(n_parts=2, normals=True), steps=10)
    pts = torch.zeros(1, 64, 3)
    memory, g = net.encode(pts, torch.zeros(1, 64, 3))
    assert memory.shape[:2] == (1, 64) and g.shape == (1, 2 * net.config.point_width)
    with pytest.raises(ConfigError, match="normals"):
        net.encode(pts)


def test_point_moments_agree_with_a_direct_computation() -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2, 40, 6))
    got = point_moments(torch.tensor(x)).numpy()
    for b in range(2):
        y = x[b].copy()
        y[:, :3] *= MOMENT_SCALE
        second = [np.mean(y[:, i] * y[:, j]) for i in range(6) for j in range(i, 6)]
        np.testing.assert_allclose(got[b], np.concatenate([y.mean(axis=0), second]), rtol=1e-10)


def test_moment_pooling_reads_the_tilt_of_a_plane() -> None:
    """A plane z = 0 turned by 1 deg about y: the pooled x*z moment moves by exactly
    -sin cos mean(x^2), a signal spread over every point rather than a few extreme ones."""
    rng = np.random.default_rng(2)
    plane = np.c_[rng.uniform(-0.2, 0.2, (512, 2)), np.zeros(512)]
    a = np.radians(1.0)
    turned = plane @ np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]).T
    m0, m1 = (point_moments(torch.tensor(p[None])).numpy()[0] for p in (plane, turned))
    xz = 3 + 2  # after the 3 means, the upper triangle runs xx, xy, xz, ...
    expected = -np.sin(a) * np.cos(a) * np.mean(plane[:, 0] ** 2) * MOMENT_SCALE**2
    assert m0[xz] == pytest.approx(0.0, abs=1e-12)
    assert m1[xz] == pytest.approx(expected, rel=1e-9)


def test_rotation_head_is_optional_and_old_configs_lack_it() -> None:
    plain = DICArtNet(NetConfig(n_parts=4, **PLAIN), steps=10)
    aux = DICArtNet(NetConfig(n_parts=4, normals=False, moments=True, rot_head=True), steps=10)
    _, g = aux.encode(torch.randn(3, 64, 3))
    out = aux.kinematics(g)
    assert out["rot6"].shape == (3, 6) and out["extents"].shape == (3, 4, 3)
    assert "rot6" not in plain.kinematics(plain.encode(torch.randn(3, 64, 3))[1])


def test_shapes_of_the_denoiser_and_the_heads_and_unit_directions() -> None:
    net = DICArtNet(NetConfig(bins=30, n_parts=3, width=32, heads=4, point_width=32, memory_points=16, **PLAIN), 10)
    assert net.n_tokens == 18
    memory, g = net.encode(torch.randn(2, 50, 3))
    assert memory.shape == (2, 16, 32)  # the first memory_points point features
    logits = net.denoise(torch.randint(0, 31, (2, 18)), torch.tensor([3, 10]), memory, g)
    assert logits.shape == (2, 18, 30)
    kin = net.kinematics(g)
    assert {k: tuple(v.shape) for k, v in kin.items()} == {
        "axis": (2, 2, 3),
        "pivot": (2, 2, 3),
        "motion": (2, 2, 3),
        "rest_dir": (2, 2, 3),
        "rest_offset": (2, 2, 3),
        "slide": (2, 2),
        "extents": (2, 3, 3),
    }
    for key in ("axis", "motion", "rest_dir"):
        torch.testing.assert_close(kin[key].norm(dim=-1), torch.ones(2, 2))
    assert (kin["extents"] > 0).all()
