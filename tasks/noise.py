"""Depth noise presets, applied to rendered depth with the episode's own generator.

``none``
    Depth exactly as rendered (1 mm quantisation of the renderer).
``realistic``
    A structured-light/ToF-like sensor: Gaussian noise whose standard deviation grows with the
    square of the depth (sigma = 1.5 mm at 1 m), dropout of pixels at depth discontinuities
    (edges, with probability 0.5), a sprinkle of random dropout (0.2 %), and quantisation to
    disparity steps of a 1/8-pixel matcher on a 5 cm baseline.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tasks.errors import TaskError


class NoiseError(TaskError):
    """Unknown depth-noise preset."""


@dataclasses.dataclass(frozen=True)
class DepthNoise:
    """A depth-noise model. Zero (missing) pixels stay zero.

    Attributes:
        name: Preset name.
        sigma_at_1m: Standard deviation of the depth noise at 1 m, metres (scales with z^2).
        edge_dropout: Probability of dropping a pixel on a depth discontinuity.
        edge_jump: Depth jump that counts as a discontinuity, metres.
        random_dropout: Probability of dropping any pixel.
        disparity_step: Quantisation step in disparity (focal * baseline / z) units, or 0.
        focal_baseline: Focal length (px) times baseline (m) used for quantisation.
    """

    name: str
    sigma_at_1m: float = 0.0
    edge_dropout: float = 0.0
    edge_jump: float = 0.02
    random_dropout: float = 0.0
    disparity_step: float = 0.0
    focal_baseline: float = 230.0 * 0.05

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy copy of ``depth`` (H, W) metres; deterministic given ``rng``'s state."""
        if self.name == "none":
            return depth.copy()
        d = depth.astype(np.float64)
        valid = d > 0
        d = d + rng.normal(0.0, 1.0, d.shape) * self.sigma_at_1m * d**2
        if self.disparity_step > 0:
            with np.errstate(divide="ignore"):
                disp = np.where(valid, self.focal_baseline / np.maximum(d, 1e-6), 0.0)
            disp = np.round(disp / self.disparity_step) * self.disparity_step
            with np.errstate(divide="ignore"):
                d = np.where(disp > 0, self.focal_baseline / np.maximum(disp, 1e-9), 0.0)
        jump = np.zeros_like(valid)
        dz_x = np.abs(np.diff(depth, axis=1)) > self.edge_jump
        dz_y = np.abs(np.diff(depth, axis=0)) > self.edge_jump
        jump[:, 1:] |= dz_x
        jump[:, :-1] |= dz_x
        jump[1:, :] |= dz_y
        jump[:-1, :] |= dz_y
        drop = (jump & (rng.random(d.shape) < self.edge_dropout)) | (rng.random(d.shape) < self.random_dropout)
        out = np.where(valid & ~drop, d, 0.0)
        return out.astype(np.float32)


PRESETS: dict[str, DepthNoise] = {
    "none": DepthNoise("none"),
    "realistic": DepthNoise(
        "realistic", sigma_at_1m=0.0015, edge_dropout=0.5, random_dropout=0.002, disparity_step=0.125
    ),
}


def make_depth_noise(name: str) -> DepthNoise:
    """The preset called ``name``."""
    if name not in PRESETS:
        raise NoiseError(f"unknown depth noise {name!r}; choose one of {sorted(PRESETS)}")
    return PRESETS[name]
