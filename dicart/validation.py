"""Validation of a DICArt training run after every epoch, and the run's curves.

:func:`validate` decodes a fixed slice of the validation split and reports median errors per
part and joint (over the samples that have it) and, for a slots network, how often the layout
(the number of children) is read right (:func:`~dicart.model.network.child_count`, which the estimator uses too);
:func:`plot_curves` draws ``OUT/curves.png`` from ``OUT/log.jsonl``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from dicart.checkpoint import TrainConfig
from dicart.model.diffusion import DiscreteDiffusion
from dicart.model.network import DICArtNet, child_count
from dicart.model.tokenizer import PoseTokenizer


@torch.no_grad()
def validate(
    net: DICArtNet, diffusion: DiscreteDiffusion, tok: PoseTokenizer, val: dict[str, torch.Tensor], config: TrainConfig
) -> dict[str, float]:
    """Median rotation (deg) and translation (m) errors per part (``rot_deg_p``, ``trans_m_p``)
    and axis errors (deg) per joint (``axis_deg_j``) on the first ``config.val_samples``
    validation samples (refined decoding, flow reverse with a fixed seed; axes through the
    decoded parent rotation), over the samples that have the part; for a slots network also
    ``layout_acc``, the share of samples whose child count :func:`child_count` reads right, and
    ``seg_acc``, the share of points given their own part's slot."""
    from harness.metrics import axis_angle_error_deg, rotation_error_deg

    net.eval()
    n = min(config.val_samples, len(val["points"]))
    f, g = net.features(val["points"][:n], val["normals"][:n] if "normals" in val else None)
    memory = net.memory(f)
    gen = torch.Generator().manual_seed(0)
    _, probs = diffusion.sample(
        lambda x, t: net.denoise(x, t, memory, g), n, net.n_tokens, "flow", config.val_reverse_steps, gen
    )
    rot, trans = tok.decode_probs(probs.numpy())  # (n, P, 3, 3), (n, P, 3)
    rot_gt, trans_gt = tok.decode(val["tokens"][:n].numpy())
    present = val["present"][:n].numpy() > 0.5 if "present" in val else np.ones(rot.shape[:2], dtype=bool)
    out: dict[str, float] = {}
    for p in np.flatnonzero(present.any(axis=0)):
        has = present[:, p]
        out[f"rot_deg_{p}"] = float(
            np.median([rotation_error_deg(a, b) for a, b in zip(rot[has, p], rot_gt[has, p], strict=True)])
        )
        out[f"trans_m_{p}"] = float(np.median(np.linalg.norm(trans[has, p] - trans_gt[has, p], axis=-1)))
    kin = net.kinematics(g)
    axes = np.einsum("nij,nkj->nki", rot[:, 0], kin["axis"].numpy())  # (n, J, 3) camera frame
    for j in np.flatnonzero(present[:, 1:].any(axis=0)):
        has = present[:, j + 1]
        out[f"axis_deg_{j}"] = float(
            np.median(
                [
                    axis_angle_error_deg(a, b)
                    for a, b in zip(axes[has, j], val["axis_cam"][:n].numpy()[has, j], strict=True)
                ]
            )
        )
    if net.config.slots:
        counts = [child_count(q, range(1, net.config.n_parts)) for q in net.presence(f).numpy()]
        out["layout_acc"] = float(np.mean(np.array(counts) == present[:, 1:].sum(axis=1)))
        seg = net.segment(f).argmax(dim=-1)
        out["seg_acc"] = float((seg == val["labels"][:n]).float().mean())
    net.train()
    return out


def plot_curves(out: Path) -> Path:
    """``OUT/curves.png``: losses and validation errors per epoch, from ``OUT/log.jsonl``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    log = [json.loads(ln) for ln in (out / "log.jsonl").read_text().splitlines() if ln.strip()]
    epochs = [e["epoch"] for e in log]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for key in ("token_loss", "kin_loss"):
        axes[0].plot(epochs, [e[key] for e in log], label=key)
    for prefix, ax, unit in (("rot_deg_", axes[1], "deg"), ("axis_deg_", axes[1], "deg"), ("trans_m_", axes[2], "m")):
        for key in sorted(k for k in log[-1] if k.startswith(prefix)):
            ax.plot(epochs, [e.get(key, np.nan) for e in log], label=key)
        ax.set_ylabel(f"validation median ({unit})")
    for ax in axes:
        ax.set_yscale("log" if ax is not axes[0] else "linear")
        ax.set_xlabel("epoch")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "curves.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
