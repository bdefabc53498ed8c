"""A-NCSH's point network: a PointNet segmentation backbone (per-point features beside the
cloud's max-pooled global feature, in place of the paper's PointNet++ to train on a CPU) and
the paper's per-point heads, plus one global head for each part's normalised box extents."""

from __future__ import annotations

import dataclasses
import itertools

import torch
from torch import nn


@dataclasses.dataclass(frozen=True)
class ANCSHConfig:
    """Sizes of an :class:`ANCSHNet`.

    Attributes:
        n_parts: P, parts of the category (the root first).
        width: Per-point feature width.
        global_width: Global feature width.
    """

    n_parts: int
    width: int = 128
    global_width: int = 512

    @property
    def n_joints(self) -> int:
        return self.n_parts - 1


def _mlp(*sizes: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), nn.LayerNorm(b), nn.GELU()]
    return nn.Sequential(*layers)


class ANCSHNet(nn.Module):
    """Heads for centred points (B, N, 3), as a dict: ``seg`` (B, N, P) logits; ``npcs``
    (B, N, P, 3), every part's NPCS guess (read the point's own part's); ``naocs`` (B, N, 3);
    ``heat`` (B, N, J) in [0, 1]; ``unitvec`` and ``axis`` (B, N, J, 3), unit; ``ext_n`` (B, P, 3)."""

    def __init__(self, config: ANCSHConfig) -> None:
        super().__init__()
        c = config
        self.config = c
        self.local = _mlp(3, 64, c.width)
        self.lift = _mlp(c.width, 256, c.global_width)
        self.fuse = _mlp(c.width + c.global_width, 256, c.width)
        j, p = c.n_joints, c.n_parts
        self.point_head = nn.Linear(c.width, p + 3 * p + 3 + j + 3 * j + 3 * j)
        self.ext_head = nn.Sequential(nn.Linear(c.global_width, 128), nn.GELU(), nn.Linear(128, 3 * p))

    def forward(self, points: torch.Tensor) -> dict[str, torch.Tensor]:
        b, n, _ = points.shape
        j, p = self.config.n_joints, self.config.n_parts
        f = self.local(points)  # (B, N, W)
        g = self.lift(f).max(dim=1).values  # (B, G)
        h = self.fuse(torch.cat([f, g[:, None].expand(b, n, -1)], dim=-1))
        out = self.point_head(h)
        sizes = [p, 3 * p, 3, j, 3 * j, 3 * j]
        seg, npcs, naocs, heat, unitvec, axis = out.split(sizes, dim=-1)
        return {
            "seg": seg,
            "npcs": npcs.reshape(b, n, p, 3),
            "naocs": naocs,
            "heat": torch.sigmoid(heat),
            "unitvec": nn.functional.normalize(unitvec.reshape(b, n, j, 3), dim=-1),
            "axis": nn.functional.normalize(axis.reshape(b, n, j, 3), dim=-1),
            "ext_n": nn.functional.softplus(self.ext_head(g).reshape(b, p, 3)) + 1e-3,
        }


def ancsh_loss(out: dict[str, torch.Tensor], batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The training losses (means) of one batch of :func:`~baselines.ancsh.targets.dataset_targets`
    rows: part segmentation (cross-entropy), NPCS on each point's own part and NAOCS (L2), and
    on the child parts' points the heat (L2), the unit vectors to the axes and the axes (1 - cos)."""
    labels = batch["labels"]  # (B, N)
    p = out["seg"].shape[-1]
    seg = nn.functional.cross_entropy(out["seg"].reshape(-1, p), labels.reshape(-1))
    own = torch.gather(out["npcs"], 2, labels[..., None, None].expand(-1, -1, 1, 3))[:, :, 0]
    npcs = (own - batch["npcs"]).norm(dim=-1).mean()
    naocs = (out["naocs"] - batch["naocs"]).norm(dim=-1).mean()
    heat = ((out["heat"] - batch["heat"]) ** 2).mean()
    child = torch.stack([labels == k + 1 for k in range(p - 1)], dim=-1).float()  # (B, N, J)
    weight = child / child.sum().clamp(min=1.0)
    unit = ((1 - (out["unitvec"] * batch["unitvec"]).sum(-1)) * weight).sum()
    axis_t = batch["axis_n"][:, None].expand_as(out["axis"])
    axis = ((1 - (out["axis"] * axis_t).sum(-1)) * weight).sum()
    ext = (out["ext_n"] - batch["ext_n"]).abs().mean()
    total = seg + 10 * npcs + 10 * naocs + heat + unit + axis + 10 * ext
    return {
        "total": total,
        "seg": seg,
        "npcs": npcs,
        "naocs": naocs,
        "heat": heat,
        "unit": unit,
        "axis": axis,
        "ext": ext,
    }
