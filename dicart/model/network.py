"""The DICArt network: a point encoder, the token denoiser and the kinematic heads.

Plain PyTorch, no custom kernels, sized to train on a laptop CPU. Its sizes are a
:class:`~dicart.checkpoint.NetConfig`; :func:`load_network` rebuilds one from a checkpoint.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dicart.checkpoint import Checkpoint, NetConfig, load_checkpoint
from dicart.errors import CheckpointError, ConfigError
from dicart.model.tokenizer import TOKENS_PER_PART


def point_normals(points: torch.Tensor, k: int = 16, chunk: int = 32) -> torch.Tensor:
    """Unit surface normals (B, N, 3) of camera-frame clouds (B, N, 3), facing the camera.

    Each normal is the least-variance direction of the point's k nearest neighbours; pooled
    (see :func:`point_moments`) they carry the orientation of the object's large faces.
    """
    out = []
    for batch in points.split(chunk):
        d = torch.cdist(batch, batch)  # (b, N, N)
        idx = d.topk(k, dim=-1, largest=False).indices  # (b, N, k)
        nb = torch.gather(batch[:, None].expand(-1, batch.shape[1], -1, -1), 2, idx[..., None].expand(-1, -1, -1, 3))
        nb = nb - nb.mean(dim=2, keepdim=True)
        cov = nb.transpose(-1, -2) @ nb  # (b, N, 3, 3)
        n = torch.linalg.eigh(cov.double()).eigenvectors[..., 0].to(batch.dtype)  # smallest eigenvalue
        facing = (n * batch).sum(-1, keepdim=True) > 0  # the camera sits at the origin
        out.append(torch.where(facing, -n, n))
    return torch.cat(out)


PRESENCE_POINTS = 8
"""Points a child slot needs, confidently its own, to be present (see :meth:`DICArtNet.presence`)."""

MOMENT_SCALE = 4.0  # centred coordinates (tenths of a metre) scaled to about unit size before pooling


def point_moments(x: torch.Tensor) -> torch.Tensor:
    """First and second moments (B, D + D(D+1)/2) of per-point inputs (B, N, D).

    Coordinates are scaled by ``MOMENT_SCALE``; with normals the moments hold the normals'
    mean and scatter and their correlation with position. These are averages over every
    point, so they carry the orientation of the large faces precisely, where max pooling reads
    it from a few extreme points: on the drawer data a small MLP on these moments alone regressed
    the body's rotation to 1.2 deg (validation median), while the encoder's pooled features,
    trained to regress it the same way, stayed at 2.3 deg or worse.
    """
    x = torch.cat([x[..., :3] * MOMENT_SCALE, x[..., 3:]], dim=-1)
    d = x.shape[-1]
    iu = torch.triu_indices(d, d)
    second = torch.einsum("bni,bnj->bij", x, x) / x.shape[1]
    return torch.cat([x.mean(dim=1), second[:, iu[0], iu[1]]], dim=-1)


class PointEncoder(nn.Module):
    """Shared per-point MLP; returns per-point features (B, N, C) and a global feature (B, 2C):
    max- and mean-pooled features, plus an embedding of :func:`point_moments` with ``moments``."""

    def __init__(self, width: int, in_dim: int = 3, moments: bool = False) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(in_dim, 64), nn.GELU(), nn.Linear(64, 128), nn.GELU(), nn.Linear(128, width))
        self.mlp2 = nn.Sequential(nn.Linear(2 * width, width), nn.GELU(), nn.Linear(width, width))
        n_mom = in_dim + in_dim * (in_dim + 1) // 2
        self.moments = nn.Sequential(nn.Linear(n_mom, 256), nn.GELU(), nn.Linear(256, 2 * width)) if moments else None

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.mlp(points)  # (B, N, C)
        g = f.max(dim=1).values  # (B, C)
        f = self.mlp2(torch.cat([f, g[:, None].expand_as(f)], dim=-1))  # (B, N, C): local + global context
        g = torch.cat([f.max(dim=1).values, f.mean(dim=1)], dim=-1)  # (B, 2C)
        if self.moments is not None:
            g = g + self.moments(point_moments(points))
        return f, g


def timestep_embedding(t: torch.Tensor, dim: int, steps: int) -> torch.Tensor:
    """Sinusoidal embedding (B, dim) of integer steps t (B,)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10_000.0) * torch.arange(half, dtype=torch.float32) / half)
    angles = (t.float() / steps * 1000.0)[:, None] * freqs[None]
    return torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)


class DICArtNet(nn.Module):
    """x0 logits for every pose token from (x_t, t, points), plus the kinematic heads.

    Heads (camera frame, point-cloud-centroid origin, metres, unless said otherwise):
        ``axis`` (J, 3) joint directions u in the parent's frame; ``pivot`` (J, 3) the axis point
        nearest the centroid; ``motion`` (J, 3) motion axis b (the estimator orthogonalises it
        against u once u is in the camera frame); ``rest_dir`` (J, 3)
        the rest direction of b in the parent's canonical frame; ``rest_offset`` (J, 3) the
        child's closed-state box centre in the parent frame; ``slide`` (J,) prismatic state;
        ``extents`` (P, 3) box half-sizes; with ``rot_head``, ``rot6`` (6,) the parent's
        camera-frame rotation, its first two columns (a training signal for the encoder only);
        With ``slots`` the network also segments the points into its part slots
        (:meth:`segment`), and a child slot is present when points are confidently its own
        (:meth:`presence`).
    """

    def __init__(self, config: NetConfig, steps: int) -> None:
        """Build the network with freshly initialised weights (drawn from torch's global RNG).

        Args:
            config: Sizes and inputs.
            steps: T, the diffusion steps the time embedding is scaled to.
        """
        super().__init__()
        c = config
        self.config, self.steps = c, steps
        self.points = PointEncoder(c.point_width, 6 if c.normals else 3, c.moments)
        self.point_proj = nn.Linear(c.point_width, c.width)
        self.token_embed = nn.Embedding(TOKENS_PER_PART * (c.bins + 1), c.width)
        self.pos_embed = nn.Parameter(torch.zeros(1, c.n_parts * TOKENS_PER_PART, c.width))
        self.time_mlp = nn.Sequential(nn.Linear(c.width, c.width), nn.GELU(), nn.Linear(c.width, c.width))
        self.cond_proj = nn.Linear(2 * c.point_width, c.width)
        layer = nn.TransformerDecoderLayer(c.width, c.heads, 2 * c.width, c.dropout, batch_first=True, norm_first=True)
        self.decoder = nn.TransformerDecoder(layer, c.layers)
        self.out = nn.Sequential(nn.LayerNorm(c.width), nn.Linear(c.width, c.bins))
        j, p = c.n_joints, c.n_parts
        hidden = 256
        self.kin_head = nn.Sequential(
            nn.Linear(2 * c.point_width, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, j * 16 + p * 3 + (6 if c.rot_head else 0)),
        )
        self.seg = nn.Linear(c.point_width, p) if c.slots else None
        nn.init.normal_(self.pos_embed, std=0.02)

    @property
    def n_tokens(self) -> int:
        """L, pose tokens of an object: 6 per part."""
        return self.config.n_parts * TOKENS_PER_PART

    @classmethod
    def from_checkpoint(cls, checkpoint: Checkpoint) -> DICArtNet:
        """The network a loaded checkpoint describes, with its weights (in training mode).

        Raises:
            CheckpointError: the weights do not fit the configuration.
        """
        net = cls(checkpoint.net, checkpoint.train.steps)
        try:
            net.load_state_dict(checkpoint.state_dict)
        except RuntimeError as exc:
            raise CheckpointError(
                f"{checkpoint.path}: the weights do not fit its network configuration: {exc}"
            ) from exc
        return net

    def features(self, points: torch.Tensor, normals: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-point features (B, N, C) and the global feature (B, 2C) of centred points
        (B, N, 3) and, for a network with ``normals``, their normals (B, N, 3)."""
        if self.config.normals:
            if normals is None:
                raise ConfigError("this network reads surface normals beside the points; pass them too")
            points = torch.cat([points, normals], dim=-1)
        f, g = self.points(points)  # (B, N, C), (B, 2C)
        return f, g

    def memory(self, f: torch.Tensor) -> torch.Tensor:
        """The point features (B, M, width) the tokens cross-attend to: the first M (points arrive shuffled)."""
        return self.point_proj(f[:, : self.config.memory_points])

    def encode(self, points: torch.Tensor, normals: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`memory` and the global feature (B, 2C) of the points (see :meth:`features`)."""
        f, g = self.features(points, normals)
        return self.memory(f), g

    def segment(self, f: torch.Tensor) -> torch.Tensor:
        """Part-slot logits (B, N, P) of every point (a slots network), from :meth:`features`."""
        if self.seg is None:
            raise ConfigError("only a slots network segments its points")
        return self.seg(f)

    def presence(self, f: torch.Tensor) -> torch.Tensor:
        """Per child slot (B, J), the :data:`PRESENCE_POINTS`-th largest probability any point has
        of being that child's: near 1 when that many points are confidently the child's, so a
        few stray points do not make a child."""
        prob = torch.softmax(self.segment(f), dim=-1)[..., 1:]  # (B, N, J)
        k = min(PRESENCE_POINTS, prob.shape[1])
        return prob.topk(k, dim=1).values[:, k - 1]

    def denoise(self, xt: torch.Tensor, t: torch.Tensor, memory: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        """x0 logits (B, L, K) for tokens x_t (B, L) at steps t (B,)."""
        slot = torch.arange(xt.shape[1], device=xt.device) % TOKENS_PER_PART  # (L,) slot of each position
        h = self.token_embed(slot * (self.config.bins + 1) + xt) + self.pos_embed[:, : xt.shape[1]]  # (B, L, W)
        cond = self.time_mlp(timestep_embedding(t, self.config.width, self.steps)) + self.cond_proj(g)  # (B, W)
        h = h + cond[:, None]
        return self.out(self.decoder(h, memory))  # (B, L, K)

    def kinematics(self, g: torch.Tensor) -> dict[str, torch.Tensor]:
        """The kinematic heads (see the class doc) from the global feature (B, 2C): tensors
        (B, J, 3), ``slide`` (B, J), ``extents`` (B, P, 3), ``rot6`` (B, 6)."""
        c = self.config
        j, p = c.n_joints, c.n_parts
        raw = self.kin_head(g)  # (B, J*16 + P*3 [+ 6])
        jr = raw[:, : j * 16].reshape(-1, j, 16)  # (B, J, 16): axis, pivot, motion, rest_dir, rest_offset, slide
        return {
            "axis": nn.functional.normalize(jr[..., 0:3], dim=-1),
            "pivot": jr[..., 3:6],
            "motion": nn.functional.normalize(jr[..., 6:9], dim=-1),
            "rest_dir": nn.functional.normalize(jr[..., 9:12], dim=-1),
            "rest_offset": jr[..., 12:15],
            "slide": jr[..., 15],
            "extents": nn.functional.softplus(raw[:, j * 16 : j * 16 + p * 3].reshape(-1, p, 3)) + 1e-3,
        } | ({"rot6": raw[:, j * 16 + p * 3 :]} if c.rot_head else {})


def child_count(presence: np.ndarray, counts: Iterable[int]) -> int:
    """The most likely number of children among ``counts`` from the presence probabilities
    (J,) of the child slots, children being a prefix of the slots (``docs/parts.md``): the
    count k maximising sum_{j<k} log p_j + sum_{j>=k} log(1 - p_j)."""
    p = np.clip(np.asarray(presence, dtype=np.float64), 1e-9, 1 - 1e-9)
    score = {k: float(np.log(p[:k]).sum() + np.log1p(-p[k:]).sum()) for k in counts}
    return max(score, key=lambda k: score[k])


def _grow(src: torch.Tensor, n_old: int, n_new: int, width: int, dim: int = 0) -> torch.Tensor:
    """``src``'s ``dim`` laid out as ``n_old`` blocks of ``width``, resized to ``n_new`` blocks: the
    first blocks kept, new ones copies of the last (a new drawer slot starts as the last drawer)."""
    blocks = list(src.split(width, dim=dim))[:n_old]
    blocks = blocks[:n_new] + [blocks[-1]] * max(n_new - n_old, 0)
    return torch.cat(blocks, dim=dim)


def warm_start(net: DICArtNet, source: DICArtNet) -> None:
    """Load ``source``'s weights into ``net`` where they fit: the same sizes but for the number
    of parts. Per-part blocks (position embeddings, the kinematic head's rows per joint and per
    part) are kept for the parts both have, and a slot ``source`` lacks starts as its last one;
    the segmentation head, which ``source`` lacks, keeps its fresh weights.

    Raises:
        CheckpointError: the two differ in anything but the number of parts and ``slots``.
    """

    def sizes(config: NetConfig) -> NetConfig:
        return dataclasses.replace(config, n_parts=2, slots=False)

    if sizes(net.config) != sizes(source.config):
        raise CheckpointError(f"cannot start from a network of other sizes: {source.config} for {net.config}")
    p0, p1 = source.config.n_parts, net.config.n_parts
    j0, j1 = p0 - 1, p1 - 1
    state = source.state_dict()
    pos = state["pos_embed"]
    state["pos_embed"] = _grow(pos, p0, p1, TOKENS_PER_PART, dim=1)
    last = f"kin_head.{len(net.kin_head) - 1}"
    for suffix in ("weight", "bias"):
        w = state[f"{last}.{suffix}"]
        rest = w[j0 * 16 + p0 * 3 :]
        state[f"{last}.{suffix}"] = torch.cat(
            [_grow(w[: j0 * 16], j0, j1, 16), _grow(w[j0 * 16 : j0 * 16 + p0 * 3], p0, p1, 3), rest]
        )
    for key in [k for k in state if k.startswith("seg.")]:
        del state[key]
    own = net.state_dict()
    own.update(state)
    net.load_state_dict(own)


def load_network(path: Path | str, category: str | None = None) -> tuple[DICArtNet, Checkpoint]:
    """Rebuild the network a checkpoint file holds; never executes code from the file.

    Args:
        path: The checkpoint.
        category: If given, the category it must have been trained for.

    Returns:
        The network (in training mode) and the checkpoint it came from.

    Raises:
        CheckpointError: see :func:`dicart.checkpoint.load_checkpoint`, and weights that do
            not fit the configuration.
    """
    checkpoint = load_checkpoint(path, category)
    return DICArtNet.from_checkpoint(checkpoint), checkpoint
