"""The continuous twin's network: DICArt's trained point encoder and kinematic heads, frozen, and
a score network over the parts' pose vectors in place of DICArt's token denoiser.

Everything but the pose diffusion is DICArt's own (:class:`dicart.model.DICArtNet`): the point
encoder (normals, moment pooling), the point features the poses cross-attend to, the global
feature that conditions them and the kinematic heads whose joints place the children on the
parent (:func:`dicart.estimator.to_estimate`). Their weights come from a DICArt checkpoint and
stay fixed in training, so a comparison of the two measures discrete against continuous
diffusion of the same poses from the same features, nothing else.

The score network mirrors DICArt's denoiser: a pre-norm transformer decoder of DICArt's width,
depth and heads over one token per part (its noisy pose vector, preconditioned and embedded),
each with a learned part embedding and the sum of a noise-level embedding and the projected
global feature, cross-attending to the same point features.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from baselines.genpose.edm import POSE_DIM, Denoiser, preconditioning
from dicart.model import DICArtNet, timestep_embedding
from dicart.model.fast_denoise import cache_layers, run_layers


@dataclasses.dataclass(frozen=True)
class ScoreConfig:
    """Sizes of the score network; the defaults are DICArt's denoiser's."""

    width: int = 128
    layers: int = 4
    heads: int = 4


class GenPoseNet(nn.Module):
    """D(x; sigma) for the part poses of a point cloud, over a frozen DICArt encoder.

    Args:
        dicart: A DICArt network of one layout (not a slots one); its weights are frozen here.
        config: The score network's sizes.
        frame: The frame the DICArt network reads (its training configuration's, :mod:`dicart.frames`).
    """

    def __init__(self, dicart: DICArtNet, config: ScoreConfig, frame: str) -> None:
        super().__init__()
        if dicart.config.slots:
            raise ValueError("the continuous twin is built on a fixed-layout DICArt network, not a slots one")
        self.dicart, self.config, self.frame = dicart, config, frame
        for p in self.dicart.parameters():
            p.requires_grad_(False)
        c, w = dicart.config, config.width
        self.n_parts = c.n_parts
        self.memory_proj = nn.Linear(c.width, w)
        self.pose_in = nn.Linear(POSE_DIM, w)
        self.part_embed = nn.Parameter(torch.zeros(1, c.n_parts, w))
        self.noise_mlp = nn.Sequential(nn.Linear(w, w), nn.GELU(), nn.Linear(w, w))
        self.cond_proj = nn.Linear(2 * c.point_width, w)
        layer = nn.TransformerDecoderLayer(w, config.heads, 2 * w, 0.0, batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, config.layers)
        self.pose_out = nn.Sequential(nn.LayerNorm(w), nn.Linear(w, POSE_DIM))
        nn.init.normal_(self.part_embed, std=0.02)

    def train(self, mode: bool = True) -> GenPoseNet:
        """Training mode for the score network; DICArt's part always stays in eval mode."""
        super().train(mode)
        self.dicart.eval()
        return self

    def trainable(self) -> list[nn.Parameter]:
        """The score network's parameters (DICArt's are frozen)."""
        return [p for p in self.parameters() if p.requires_grad]

    @torch.no_grad()
    def condition(self, points: torch.Tensor, normals: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        """DICArt's point memory (B, M, width) and global feature (B, 2C) of centred points (B, N, 3)
        (its kinematic heads read the latter: ``self.dicart.kinematics(g)``)."""
        f, g = self.dicart.features(points, normals)
        return self.dicart.memory(f), g

    def _tokens(self, x: torch.Tensor, sigma: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        """The decoder's input tokens (B, P, W): embedded preconditioned poses plus conditioning."""
        _, _, c_in, c_noise = preconditioning(sigma)
        emb = timestep_embedding(c_noise * 1000.0, self.config.width, 1000)  # the sinusoids of c_noise
        cond = self.noise_mlp(emb) + self.cond_proj(g)  # (B, W)
        return self.pose_in(c_in[:, None, None] * x) + self.part_embed + cond[:, None]

    def _output(self, x: torch.Tensor, sigma: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        c_skip, c_out, _, _ = preconditioning(sigma)
        return c_skip[:, None, None] * x + c_out[:, None, None] * self.pose_out(h)

    def denoise(self, x: torch.Tensor, sigma: torch.Tensor, memory: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        """D(x; sigma) (B, P, 9) of noisy pose vectors x (B, P, 9) at noise levels sigma (B,)."""
        h = self.decoder(self._tokens(x, sigma, g), self.memory_proj(memory))
        return self._output(x, sigma, h)

    @torch.no_grad()
    def sampling_denoiser(self, memory: torch.Tensor, g: torch.Tensor) -> Denoiser:
        """:meth:`denoise` for one cloud's memory (1, M, width) and global feature (1, 2C), for any
        number of candidates: the cross-attention keys and values projected once
        (:func:`dicart.model.fast_denoise.cache_layers`), in inference only."""
        layers = cache_layers(self.decoder, self.memory_proj(memory), self.config.heads)

        def denoiser(x: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
            h = run_layers(layers, self._tokens(x, sigma, g.expand(len(x), -1)), self.config.heads)
            return self._output(x, sigma, h)

        return denoiser
