"""Continuous score diffusion over part poses: the pose vector, the noise levels, the loss and the samplers.

A part's pose is a 9-vector: its rotation's first two columns (the continuous 6D representation
of Zhou et al. 2019, which GenPose diffuses too) and its centroid-relative translation divided by
``TRANS_SCALE``, so that both halves are of about unit size. The diffusion is variance-exploding
(x_sigma = x_0 + sigma n, n ~ N(0, I)), trained and sampled as in Karras et al. 2022 (EDM):

- the denoiser D(x; sigma) = c_skip x + c_out F(c_in x, c_noise) with c_skip = sd^2 / (sigma^2 + sd^2),
  c_out = sigma sd / sqrt(sigma^2 + sd^2), c_in = 1 / sqrt(sigma^2 + sd^2), c_noise = ln(sigma) / 4
  (sd = ``SIGMA_DATA``); the score is (D(x; sigma) - x) / sigma^2;
- training draws ln(sigma) ~ N(P_MEAN, P_STD^2) and weighs the squared error of D by
  (sigma^2 + sd^2) / (sigma sd)^2;
- sampling starts from N(0, SIGMA_MAX^2 I) and follows the noise levels of Karras' rho = 7
  schedule to 0: ``ode`` integrates the probability-flow ODE dx/dsigma = (x - D(x; sigma)) / sigma
  with Heun's method (Euler on the last step), ``sde`` takes reverse-SDE Euler-Maruyama steps
  x <- x + (sigma_i^2 - sigma_{i+1}^2) score + sqrt(sigma_i^2 - sigma_{i+1}^2) n.

The sampled 6-vectors are turned into rotations by Gram-Schmidt (:func:`to_pose`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

TRANS_SCALE = 0.25  # metres per unit of the translation half of the pose vector
SIGMA_DATA = 0.5
SIGMA_MIN, SIGMA_MAX = 0.002, 3.0
P_MEAN, P_STD = -1.2, 1.2
RHO = 7.0
SAMPLERS = ("ode", "sde")
POSE_DIM = 9

Denoiser = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""(x (B, P, 9), sigma (B,)) -> D(x; sigma) (B, P, 9)."""


def pose_vector(rot: torch.Tensor, trans: torch.Tensor) -> torch.Tensor:
    """Pose vectors (..., 9) of rotations (..., 3, 3) and centroid-relative translations (..., 3), metres."""
    cols = rot[..., :, :2].transpose(-1, -2).reshape(*rot.shape[:-2], 6)  # first column, then the second
    return torch.cat([cols, trans / TRANS_SCALE], dim=-1)


def to_pose(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (..., 3, 3) and translations (..., 3), metres, of pose vectors (..., 9): the
    first column normalised, the second made orthogonal to it and normalised, the third their
    cross product."""
    a, b = x[..., 0:3], x[..., 3:6]
    c1 = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b - (b * c1).sum(-1, keepdims=True) * c1
    c2 = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    rot = np.stack([c1, c2, np.cross(c1, c2)], axis=-1)
    return rot, x[..., 6:9] * TRANS_SCALE


def preconditioning(sigma: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """c_skip, c_out, c_in, c_noise (each shaped like ``sigma``)."""
    s2, d2 = sigma**2, SIGMA_DATA**2
    return d2 / (s2 + d2), sigma * SIGMA_DATA / (s2 + d2).sqrt(), 1.0 / (s2 + d2).sqrt(), sigma.log() / 4.0


def sample_sigma(n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """Training noise levels (n,): ln(sigma) ~ N(P_MEAN, P_STD^2)."""
    return (P_MEAN + P_STD * torch.randn(n, generator=generator)).exp()


def loss(denoised: torch.Tensor, x0: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """EDM's weighted squared error of the denoised (B, P, 9) against the clean (B, P, 9) at sigma (B,)."""
    weight = (sigma**2 + SIGMA_DATA**2) / (sigma * SIGMA_DATA) ** 2
    return (weight[:, None, None] * (denoised - x0) ** 2).mean()


def noise_levels(steps: int) -> torch.Tensor:
    """sigma_0 = SIGMA_MAX > ... > sigma_{steps-1} = SIGMA_MIN, then 0 (steps + 1 values): rho = 7."""
    i = torch.arange(steps, dtype=torch.float64)
    frac = i / max(steps - 1, 1)
    lo, hi = SIGMA_MIN ** (1 / RHO), SIGMA_MAX ** (1 / RHO)
    sig = (hi + frac * (lo - hi)) ** RHO
    return torch.cat([sig, torch.zeros(1, dtype=torch.float64)]).float()


@torch.no_grad()
def sample(
    denoiser: Denoiser,
    shape: tuple[int, int],
    steps: int = 18,
    sampler: str = "ode",
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Pose vectors (B, P, 9) drawn by the reverse process (module doc).

    Args:
        denoiser: D(x; sigma).
        shape: (B, P): candidates and parts.
        steps: Noise levels; ``ode`` calls the denoiser 2 steps - 1 times, ``sde`` ``steps`` times.
        sampler: One of :data:`SAMPLERS`.
        generator: The random source of the start (and of the ``sde`` noise).
    """
    if sampler not in SAMPLERS:
        raise ValueError(f"sampler must be one of {SAMPLERS}, got {sampler!r}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    b, p = shape
    sig = noise_levels(steps)
    x = torch.randn(b, p, POSE_DIM, generator=generator) * sig[0]
    for i in range(steps):
        s, s_next = sig[i], sig[i + 1]
        d = denoiser(x, s.expand(b))
        if sampler == "sde":
            var = s**2 - s_next**2
            score = (d - x) / s**2
            x = x + var * score
            if s_next > 0:
                x = x + math.sqrt(float(var)) * torch.randn(x.shape, generator=generator)
            continue
        slope = (x - d) / s
        x_next = x + (s_next - s) * slope
        if s_next > 0:  # Heun's correction
            slope_next = (x_next - denoiser(x_next, s_next.expand(b))) / s_next
            x_next = x + (s_next - s) * 0.5 * (slope + slope_next)
        x = x_next
    return x
