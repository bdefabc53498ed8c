"""The continuous diffusion of the twin against independent computations: the pose vector's
round trip, EDM's preconditioning identities, and the samplers on a distribution whose exact
denoiser is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from baselines.genpose import edm
from baselines.genpose.estimator import consensus

pytestmark = pytest.mark.unit


def test_pose_vectors_round_trip_and_orthonormalise() -> None:
    rot = Rotation.random(50, random_state=1).as_matrix()
    trans = np.random.default_rng(2).normal(scale=0.3, size=(50, 3))
    x = edm.pose_vector(torch.tensor(rot), torch.tensor(trans)).numpy()
    assert x.shape == (50, 9)
    np.testing.assert_allclose(x[:, :3], rot[:, :, 0])  # the first column, then the second
    np.testing.assert_allclose(x[:, 3:6], rot[:, :, 1])
    back_rot, back_trans = edm.to_pose(x)
    np.testing.assert_allclose(back_rot, rot, atol=1e-12)
    np.testing.assert_allclose(back_trans, trans, atol=1e-12)
    noisy_rot, _ = edm.to_pose(x + np.random.default_rng(3).normal(scale=0.2, size=x.shape))
    np.testing.assert_allclose(
        np.einsum("nji,njk->nik", noisy_rot, noisy_rot), np.broadcast_to(np.eye(3), (50, 3, 3)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(noisy_rot), 1.0, atol=1e-12)


def test_preconditioning_gives_the_network_a_unit_variance_target() -> None:
    """EDM's conditions: c_in x has unit variance, the network's target (x0 - c_skip x) / c_out
    too, and the loss weight is 1 / c_out^2 (so the loss is the plain error of that target)."""
    sigma = torch.tensor([0.002, 0.05, 0.5, 1.0, 3.0], dtype=torch.float64)
    c_skip, c_out, c_in, c_noise = edm.preconditioning(sigma)
    sd2 = edm.SIGMA_DATA**2
    np.testing.assert_allclose(c_in**2 * (sd2 + sigma**2), 1.0)
    np.testing.assert_allclose(((1 - c_skip) ** 2 * sd2 + c_skip**2 * sigma**2) / c_out**2, 1.0)
    np.testing.assert_allclose(c_noise, np.log(sigma.numpy()) / 4)
    gen = torch.Generator().manual_seed(0)
    x0, f, f_target = (torch.randn(5, 2, 9, generator=gen, dtype=torch.float64) for _ in range(3))
    x = x0 + sigma[:, None, None] * f_target  # any noisy input: the target below follows from it
    target = (x0 - c_skip[:, None, None] * x) / c_out[:, None, None]
    denoised = c_skip[:, None, None] * x + c_out[:, None, None] * f
    assert float(edm.loss(denoised, x0, sigma)) == pytest.approx(float(((f - target) ** 2).mean()), rel=1e-12)


def test_noise_levels_fall_from_the_largest_to_the_smallest_then_zero() -> None:
    s = edm.noise_levels(18)
    assert len(s) == 19 and float(s[-1]) == 0.0
    assert float(s[0]) == pytest.approx(edm.SIGMA_MAX, rel=1e-6) and float(s[-2]) == pytest.approx(
        edm.SIGMA_MIN, rel=1e-5
    )
    assert bool((s[1:] < s[:-1]).all())


def _gaussian_denoiser(mu: torch.Tensor, s: float):  # type: ignore[no-untyped-def]
    """The exact D(x; sigma) of x0 ~ N(mu, s^2) per coordinate: mu + s^2 / (s^2 + sigma^2) (x - mu)."""

    def exact(x: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
        return mu + s**2 / (s**2 + sigma[:, None, None] ** 2) * (x - mu)

    return exact


def test_the_ode_follows_the_exact_flow_of_a_gaussian() -> None:
    """The flow of N(mu, s^2) maps x_T to mu + (x_T - mu) sqrt(s^2 + sigma_min^2) / sqrt(s^2 + sigma_max^2);
    started from N(0, sigma_max^2) (the prior, which ignores mu), it lands on
    N(mu (1 - c), (sigma_max c)^2) with c = s / sqrt(s^2 + sigma_max^2)."""
    mu, s = torch.linspace(-0.8, 0.8, 9), 0.3
    x = edm.sample(_gaussian_denoiser(mu, s), (8000, 1), 40, "ode", torch.Generator().manual_seed(1))[:, 0].double()
    c = s / np.hypot(s, edm.SIGMA_MAX)
    np.testing.assert_allclose(x.mean(0).numpy(), mu.numpy() * (1 - c), atol=0.015)
    np.testing.assert_allclose(x.std(0).numpy(), edm.SIGMA_MAX * c, rtol=0.03)


def test_the_sde_draws_the_gaussian_itself() -> None:
    """The reverse SDE forgets its start: with enough steps it draws N(mu, s^2)."""
    mu, s = torch.linspace(-0.8, 0.8, 9), 0.3
    x = edm.sample(_gaussian_denoiser(mu, s), (8000, 1), 200, "sde", torch.Generator().manual_seed(1))[:, 0].double()
    np.testing.assert_allclose(x.mean(0).numpy(), mu.numpy(), atol=0.03)
    np.testing.assert_allclose(x.std(0).numpy(), s, rtol=0.05)


def test_a_point_mass_is_reached_exactly_by_the_ode() -> None:
    target = torch.arange(9.0).reshape(1, 1, 9) / 10
    out = edm.sample(lambda x, _s: target.expand_as(x), (3, 1), steps=5)
    torch.testing.assert_close(out, target.expand(3, 1, 9))
    with pytest.raises(ValueError, match="sampler"):
        edm.sample(lambda x, _s: x, (1, 1), sampler="ddim")


def test_consensus_keeps_the_candidates_that_agree() -> None:
    base = Rotation.from_euler("z", [[0.0], [0.5], [-0.5], [3.0], [90.0]], degrees=True).as_matrix()
    chosen = consensus(base, 0.6)
    assert sorted(chosen.tolist()) == [0, 1, 2]  # the 90-degree outlier and the farthest near one dropped
    assert consensus(base, 1.0).tolist().count(4) == 1 and len(consensus(base, 0.01)) == 1
