"""Training DICArt (``apeloop train``): a model-agnostic loop over the generated dataset.

Every epoch saves ``OUT/last.pt`` (model, optimiser, epoch, config; resumed automatically after
a kill) and ``OUT/model.pt`` (weights and config only: the file the estimator loads), then logs
the losses and validation errors to ``OUT/log.jsonl``, plotted in ``OUT/curves.png``. Checkpoints hold
tensors and JSON text only and are read with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from dicart.data import load_dataset
from dicart.diffusion import DiscreteDiffusion
from dicart.kinematics import head_targets
from dicart.network import DICArtNet, NetConfig, point_normals
from dicart.tokenizer import PoseTokenizer
from harness.contract import JointType

JOINT_KIND: dict[str, JointType] = {"drawer": "prismatic", "laptop": "revolute"}
N_PARTS = {"drawer": 4, "laptop": 2}


class CheckpointError(ValueError):
    """A checkpoint is missing, corrupt or for another configuration."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """A training run (paper: lr 1e-3, batch 96, 200 epochs, T = 100, K = 360; the defaults
    here are cut to fit two CPU cores in a few hours).

    The learning rate follows a cosine from ``lr`` to ``lr_min`` over ``epochs`` (per batch), so
    the schedule, and with it the checkpoint, is a function of this config. ``samples`` keeps
    the first N training samples (0: all of them).

    ``aug_deg``: every training sample is turned about its centroid by a fresh random rotation
    of up to this angle (random axis), points and targets alike. The tasks place the camera
    relative to the object, so camera-frame rotations span only a few degrees (a constant
    predictor is 2.5 deg off on drawers); without the augmentation the network can sit near the
    mean rotation instead of reading it from the geometry.

    ``moments``: the encoder adds second-moment pooling (``dicart.network.point_moments``).
    ``rot_weight``: weight of an auxiliary loss regressing the parent's camera-frame rotation
    from the global feature (0: no such head).

    Every random draw of epoch ``e`` is seeded by ``(seed, e)``, so a resumed run draws what
    the uninterrupted one would have.
    """

    category: str
    epochs: int = 60
    batch: int = 64
    lr: float = 1e-3
    lr_min: float = 1e-5
    samples: int = 0
    aug_deg: float = 10.0
    normals: bool = True
    moments: bool = True
    rot_weight: float = 1.0
    memory_points: int = 128
    steps: int = 100
    bins: int = 360
    trans_range: float = 0.5
    uniform_mix: float = 0.0
    label_sigma: float = 1.0
    kin_weight: float = 5.0
    seed: int = 0
    val_samples: int = 64
    val_reverse_steps: int = 20


def prepare(
    data: dict[str, np.ndarray], category: str, tok: PoseTokenizer, normals: bool = True
) -> dict[str, torch.Tensor]:
    """Centred points, tokens and head targets as tensors; with ``normals``, the points' normals
    (about 9 ms a cloud on one core, so left out for a network that does not read them)."""
    pts = data["points"].astype(np.float64)
    centroid = pts.mean(axis=1)  # (N, 3)
    poses = data["poses"].astype(np.float64)  # (N, P, 4, 4)
    trans = poses[:, :, :3, 3] - centroid[:, None]
    tokens = tok.encode(poses[:, :, :3, :3], trans)
    kind = JOINT_KIND[category]
    keys = ("axis", "pivot", "motion", "rest_dir", "rest_offset", "slide")
    heads: dict[str, list[Any]] = {k: [] for k in keys}
    for i in range(len(pts)):
        per = [
            head_targets(
                poses[i, 0],
                poses[i, j + 1],
                kind,
                data["axes"][i, j].astype(np.float64),
                data["pivots"][i, j].astype(np.float64),
                float(data["states"][i, j]),
                centroid[i],
            )
            for j in range(poses.shape[1] - 1)
        ]
        for k in keys:
            heads[k].append(np.stack([p[k] for p in per]))
    out = {
        "rot": torch.tensor(poses[:, :, :3, :3]),
        "trans": torch.tensor(trans),
        "points": torch.tensor(pts - centroid[:, None], dtype=torch.float32),
        "tokens": torch.tensor(tokens),
        "extents": torch.tensor(data["extents"], dtype=torch.float32),
        "axis_cam": torch.tensor(data["axes"], dtype=torch.float32),
    }
    out.update({k: torch.tensor(np.asarray(v), dtype=torch.float32) for k, v in heads.items()})
    if normals:
        out["normals"] = point_normals(torch.tensor(pts, dtype=torch.float32))
    return out


def augment(
    batch: dict[str, torch.Tensor], tok: PoseTokenizer, max_deg: float, rng: np.random.Generator
) -> dict[str, torch.Tensor]:
    """The batch turned, sample by sample, about its centroid by a random rotation of up to
    ``max_deg`` degrees: points, part poses (re-tokenised) and the camera-frame head targets
    (pivot, motion axis, camera-frame joint axis); targets in the parent's frame stay as they are."""
    from scipy.spatial.transform import Rotation

    n = len(batch["points"])
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.deg2rad(max_deg) * rng.random(n)
    r = torch.tensor(Rotation.from_rotvec(axis * angle[:, None]).as_matrix())  # (B, 3, 3) float64
    rf = r.float()
    out = dict(batch)
    out["points"] = torch.einsum("bij,bnj->bni", rf, batch["points"])
    for key in ("pivot", "motion", "axis_cam", "normals"):
        if key in batch:  # normals only for networks that read them
            out[key] = torch.einsum("bij,bkj->bki", rf, batch[key])
    rot = torch.einsum("bij,bpjk->bpik", r, batch["rot"])
    trans = torch.einsum("bij,bpj->bpi", r, batch["trans"])
    out["rot"], out["trans"] = rot, trans
    out["tokens"] = torch.tensor(tok.encode(rot.numpy(), trans.numpy()))
    return out


def _dir(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Euclidean distance of unit vectors, 2 sin(angle / 2): linear in the angle near the optimum
    (1 - cos is quadratic there, and its vanishing gradient left directions at a few degrees) and
    monotone in it, so it has no local minimum on the sphere but the target (an L1 distance has
    them, the antipode of an axis-aligned target among them)."""
    return (a - b).norm(dim=-1).mean()


def kin_loss(
    pred: dict[str, torch.Tensor], batch: dict[str, torch.Tensor], kind: str, rot_weight: float = 0.0
) -> torch.Tensor:
    """Regression loss of the kinematic heads."""
    loss = (
        _dir(pred["axis"], batch["axis"])
        + F.l1_loss(pred["pivot"], batch["pivot"])
        + F.l1_loss(pred["rest_offset"], batch["rest_offset"])
    )
    loss = loss + F.l1_loss(pred["extents"], batch["extents"])
    if kind == "revolute":
        loss = loss + _dir(pred["motion"], batch["motion"]) + _dir(pred["rest_dir"], batch["rest_dir"])
    else:
        loss = loss + F.l1_loss(pred["slide"], batch["slide"])
    if "rot6" in pred:  # the parent's first two rotation columns, camera frame
        target = batch["rot"][:, 0, :, :2].transpose(1, 2).reshape(-1, 6).to(pred["rot6"].dtype)
        loss = loss + rot_weight * (pred["rot6"] - target).norm(dim=-1).mean()
    return loss


def save_checkpoint(path: Path, model: DICArtNet, config: TrainConfig, extra: dict[str, Any] | None = None) -> None:
    """Write a checkpoint (tensors and JSON text only) atomically."""
    blob = {
        "state_dict": model.state_dict(),
        "config": json.dumps({"train": dataclasses.asdict(config), "net": dataclasses.asdict(model.config)}),
    }
    blob.update(extra or {})
    tmp = path.with_suffix(".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)


def load_checkpoint(path: Path) -> tuple[DICArtNet, TrainConfig, dict[str, Any]]:
    """Rebuild the network from a checkpoint; never executes code from the file."""
    if not Path(path).is_file():
        raise CheckpointError(f"checkpoint {path} does not exist")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        cfg = json.loads(blob["config"])
        old = {"normals": False, "moments": False, "rot_weight": 0.0}  # older checkpoints lack these
        train = TrainConfig(**(old | cfg["train"]))
        net = DICArtNet(NetConfig(**({"axis_frame": "camera"} | cfg["net"])), train.steps)  # camera-frame axes
        net.load_state_dict(blob["state_dict"])
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(f"{path}: not a usable DICArt checkpoint ({type(exc).__name__}: {exc})") from exc
    return net, train, blob


@torch.no_grad()
def validate(
    net: DICArtNet, diffusion: DiscreteDiffusion, tok: PoseTokenizer, val: dict[str, torch.Tensor], config: TrainConfig
) -> dict[str, float]:
    """Median rotation (deg) and translation (m) errors per part and axis errors (deg) per joint
    on validation samples (refined decoding, flow reverse; axes through the decoded parent rotation)."""
    from harness.metrics import axis_angle_error_deg, rotation_error_deg

    net.eval()
    n = min(config.val_samples, len(val["points"]))
    memory, g = net.encode(val["points"][:n], val["normals"][:n] if "normals" in val else None)
    gen = torch.Generator().manual_seed(0)
    _, probs = diffusion.sample(
        lambda x, t: net.denoise(x, t, memory, g), n, net.config.n_tokens, "flow", config.val_reverse_steps, gen
    )
    rot, trans = tok.decode_probs(probs.numpy())
    rot_gt, trans_gt = tok.decode(val["tokens"][:n].numpy())
    out = {}
    for p in range(net.config.n_parts):
        out[f"rot_deg_{p}"] = float(
            np.median([rotation_error_deg(a, b) for a, b in zip(rot[:, p], rot_gt[:, p], strict=True)])
        )
        out[f"trans_m_{p}"] = float(np.median(np.linalg.norm(trans[:, p] - trans_gt[:, p], axis=-1)))
    axes = np.einsum("nij,nkj->nki", rot[:, 0], net.kinematics(g)["axis"].numpy())  # (n, J, 3) camera frame
    for j in range(net.config.n_joints):
        out[f"axis_deg_{j}"] = float(
            np.median(
                [axis_angle_error_deg(a, b) for a, b in zip(axes[:, j], val["axis_cam"][:n, j].numpy(), strict=True)]
            )
        )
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
    axes[1].set_yscale("log")
    axes[2].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("epoch")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / "curves.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _trim_log(path: Path, start: int) -> None:
    """Keep the log entries of the epochs the checkpoint holds (a kill may fall between the two)."""
    if path.exists():
        lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
        kept = []
        for ln in lines:
            try:
                if json.loads(ln)["epoch"] < start:
                    kept.append(ln)
            except (ValueError, KeyError):
                continue
        path.write_text("".join(ln + "\n" for ln in kept))


def train(config: TrainConfig, train_dir: Path, val_dir: Path, out: Path, log: Any = print) -> Path:
    """Train (or resume) into ``out``; returns the path of ``model.pt``."""
    torch.manual_seed(config.seed)
    out.mkdir(parents=True, exist_ok=True)
    tok = PoseTokenizer(config.bins, config.trans_range)
    diffusion = DiscreteDiffusion(config.bins, config.steps, config.uniform_mix)
    raw = load_dataset(train_dir)
    if config.samples:
        if len(raw["points"]) < config.samples:
            raise CheckpointError(
                f"{train_dir} holds {len(raw['points'])} samples, the config asks for {config.samples}"
            )
        raw = {k: v[: config.samples] for k, v in raw.items()}
    data = prepare(raw, config.category, tok, config.normals)
    meta = Path(train_dir) / "dataset.json"
    data_meta = json.loads(meta.read_text()) if meta.exists() else None
    val = prepare(load_dataset(val_dir), config.category, tok, config.normals)
    net_config = NetConfig(
        bins=config.bins,
        n_parts=N_PARTS[config.category],
        normals=config.normals,
        moments=config.moments,
        rot_head=config.rot_weight > 0,
        memory_points=config.memory_points,
    )
    net = DICArtNet(net_config, config.steps)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    start = 0
    last = out / "last.pt"
    if last.exists():
        net, saved, blob = load_checkpoint(last)
        if saved != config:  # the schedule depends on every field, epochs included
            raise CheckpointError(f"{last} was trained with another configuration: {saved}")
        opt = torch.optim.Adam(net.parameters(), lr=config.lr)
        opt.load_state_dict(blob["optimizer"])
        start = int(blob["epoch"]) + 1
        _trim_log(out / "log.jsonl", start)
        log(f"resuming from epoch {start}")
    kind = JOINT_KIND[config.category]
    n = len(data["points"])
    batches_per_epoch = max(n // config.batch, 1)
    for epoch in range(start, config.epochs):
        t0 = time.time()
        gen = torch.Generator().manual_seed(config.seed * 1_000_003 + epoch)
        aug_rng = np.random.default_rng([config.seed, epoch])
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(config.seed * 1000 + epoch))
        totals = np.zeros(2)
        batches = 0
        for i in range(0, n - config.batch + 1, config.batch):
            idx = perm[i : i + config.batch]
            progress = (epoch + batches / batches_per_epoch) / config.epochs
            for group in opt.param_groups:
                group["lr"] = config.lr_min + 0.5 * (config.lr - config.lr_min) * (1 + math.cos(math.pi * progress))
            b = {k: v[idx] for k, v in data.items()}
            if config.aug_deg > 0:
                b = augment(b, tok, config.aug_deg, aug_rng)
            t = torch.randint(1, config.steps + 1, (len(idx),), generator=gen)
            xt = diffusion.q_sample(b["tokens"], t, gen)
            memory, g = net.encode(b["points"], b.get("normals"))
            logits = net.denoise(xt, t, memory, g)
            l_tok = diffusion.loss(logits, b["tokens"], xt, t, tok.soft_labels(b["tokens"], config.label_sigma))
            l_kin = kin_loss(net.kinematics(g), b, kind, config.rot_weight)
            loss = l_tok + config.kin_weight * l_kin
            opt.zero_grad()
            loss.backward()
            opt.step()
            totals += [l_tok.item(), l_kin.item()]
            batches += 1
        metrics = validate(net, diffusion, tok, val, config)
        entry = {
            "epoch": epoch,
            "token_loss": totals[0] / max(batches, 1),
            "kin_loss": totals[1] / max(batches, 1),
            "seconds": time.time() - t0,
            **metrics,
        }
        record = {"data": json.dumps({"dataset": data_meta, "samples": n})}
        save_checkpoint(last, net, config, {"optimizer": opt.state_dict(), "epoch": torch.tensor(epoch), **record})
        save_checkpoint(out / "model.pt", net, config, record)
        with (out / "log.jsonl").open("a") as fh:
            fh.write(json.dumps(entry) + "\n")
        plot_curves(out)
        log(json.dumps(entry))
    return out / "model.pt"
