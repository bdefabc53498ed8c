"""DICArt as an apeloop estimator: ``--estimator dicart[:steps=100,hypotheses=1,reverse=flow,coupling=on,checkpoint=PATH]``."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dicart.diffusion import DiscreteDiffusion
from dicart.kinematics import couple, signed_angle
from dicart.network import point_normals
from dicart.tokenizer import PoseTokenizer
from dicart.train import JOINT_KIND, CheckpointError, load_checkpoint
from harness.builtin_estimators import DEFAULT_LAYOUT
from harness.contract import ArticulationEstimate, Joint, Observation, Part
from harness.estimator import Estimator, EstimatorError
from harness.geometry import make_pose

CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"
LIMITS = {"drawer": (0.0, 0.4), "laptop": (0.0, np.deg2rad(150.0))}


def mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """Chordal L2 mean (3, 3) of rotations (H, 3, 3): the projection of their sum onto SO(3)."""
    u, _, vt = np.linalg.svd(rotations.sum(axis=0))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class DICArtEstimator(Estimator):
    """Discrete-diffusion articulated pose estimation from the observed point cloud.

    Args:
        checkpoint: Model file; default ``dicart/checkpoints/<category>.pt``.
        steps: Reverse diffusion steps (<= T).
        hypotheses: Samples per observation, aggregated (rotation mean on SO(3), mean translation).
        reverse: ``flow`` (the flow decider) or ``vanilla`` (D3PM posterior step).
        coupling: ``on`` (children from parent pose + joint) or ``off`` (independent parts).
        seed: Mixed with the episode seed.
    """

    def __init__(
        self,
        checkpoint: str | None = None,
        steps: int = 100,
        hypotheses: int = 1,
        reverse: str = "flow",
        coupling: str = "on",
        seed: int = 0,
    ) -> None:
        if reverse not in ("flow", "vanilla"):
            raise EstimatorError(f"dicart: reverse must be 'flow' or 'vanilla', got {reverse!r}")
        if coupling not in ("on", "off"):
            raise EstimatorError(f"dicart: coupling must be 'on' or 'off', got {coupling!r}")
        if steps < 1 or hypotheses < 1:
            raise EstimatorError("dicart: steps and hypotheses must be >= 1")
        self.checkpoint, self.steps, self.hypotheses = checkpoint, int(steps), int(hypotheses)
        self.reverse, self.coupling, self.seed = reverse, coupling, int(seed)
        paths = [Path(checkpoint)] if checkpoint else sorted(CHECKPOINT_DIR.glob("*.pt"))
        # provenance: which weights produced a run's estimates
        self.checkpoint_sha256 = ",".join(f"{p.name}={_sha256(p)[:16]}" for p in paths if p.is_file())
        self._models: dict[str, Any] = {}
        self._gen = torch.Generator().manual_seed(self.seed)

    def reset(self, seed: int) -> None:
        self._gen = torch.Generator().manual_seed(self.seed * 1_000_003 + seed)

    def _model(self, category: str) -> Any:
        if category not in self._models:
            path = Path(self.checkpoint) if self.checkpoint else CHECKPOINT_DIR / f"{category}.pt"
            try:
                net, cfg, _ = load_checkpoint(path)
            except CheckpointError as exc:
                raise EstimatorError(f"dicart: {exc}; train one with `apeloop train --category {category}`") from exc
            if cfg.category != category:
                raise EstimatorError(f"dicart: {path} is a {cfg.category!r} model, the observation is a {category!r}")
            net.eval()
            self._models[category] = (
                net,
                cfg,
                PoseTokenizer(cfg.bins, cfg.trans_range),
                DiscreteDiffusion(cfg.bins, cfg.steps, cfg.uniform_mix),
            )
        return self._models[category]

    @torch.no_grad()
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        t0 = time.perf_counter()
        net, cfg, tok, diffusion = self._model(obs.category)
        pts = np.asarray(obs.points, dtype=np.float64)
        if len(pts) == 0:
            raise EstimatorError("dicart: empty point cloud")
        centroid = pts.mean(axis=0)
        x = torch.tensor(pts - centroid, dtype=torch.float32)[None].expand(self.hypotheses, -1, -1)  # (H, N, 3)
        normals = point_normals(torch.tensor(pts, dtype=torch.float32)[None]) if net.config.normals else None
        memory, g = net.encode(x, None if normals is None else normals.expand(self.hypotheses, -1, -1))
        _, probs = diffusion.sample(
            lambda xt, t: net.denoise(xt, t, memory, g),
            self.hypotheses,
            net.config.n_tokens,
            self.reverse,
            min(self.steps, cfg.steps),
            self._gen,
        )
        rot, trans = tok.decode_probs(probs.numpy())  # (H, P, 3, 3), (H, P, 3)
        kin = {k: v.numpy().mean(axis=0) for k, v in net.kinematics(g).items()}  # (J, ...) averaged over hypotheses
        names, _ = DEFAULT_LAYOUT[obs.category]
        kind = JOINT_KIND[obs.category]
        poses = [make_pose(mean_rotation(rot[:, p]), trans[:, p].mean(axis=0) + centroid) for p in range(len(names))]
        joints, parts = [], [Part(names[0], poses[0], kin["extents"][0])]
        for j, child in enumerate(names[1:]):
            u = kin["axis"][j]
            if net.config.axis_frame == "parent":  # the head predicts the direction in the parent's frame
                u = poses[0][:3, :3] @ u
            u = u / np.linalg.norm(u)
            q = kin["pivot"][j] + centroid
            if kind == "revolute":
                b = kin["motion"][j] - (kin["motion"][j] @ u) * u
                state = signed_angle(poses[0][:3, :3] @ kin["rest_dir"][j], b / max(np.linalg.norm(b), 1e-9), u)
            else:
                state = float(kin["slide"][j])
            child_pose = (
                couple(poses[0], kind, u, q, state, kin["rest_offset"][j]) if self.coupling == "on" else poses[j + 1]
            )
            parts.append(Part(child, child_pose, kin["extents"][j + 1]))
            lo, hi = LIMITS[obs.category]
            joints.append(Joint(names[0], child, kind, u, q, state, np.array([lo, hi])))
        return ArticulationEstimate(
            obs.category,
            tuple(parts),
            tuple(joints),
            {"latency_s": time.perf_counter() - t0, "hypotheses": self.hypotheses},
        )
