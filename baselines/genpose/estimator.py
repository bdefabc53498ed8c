"""The continuous twin of DICArt as an apeloop estimator:
``--estimator genpose[:samples=8,steps=18,sampler=ode,keep=0.6,coupling=on,checkpoint=PATH,seed=0]``.

The observation's points go through DICArt's own input path (the model frame, the centroid,
the normals) into the frozen DICArt encoder; ``samples`` candidate poses of every part are drawn
by the score network (:mod:`baselines.genpose.edm`), and the ``keep`` share of them that agree
most in rotation (:func:`consensus`) is aggregated, as DICArt aggregates its hypotheses
(:func:`dicart.estimator.to_estimate`: the chordal mean of the rotations, the mean
translation; the children from the parent pose and DICArt's kinematic heads with
``coupling=on``). GenPose ranks its candidates with a separately trained energy network before
it aggregates them; the twin has none, and ranks by agreement instead (``keep=1``: no ranking).
Checkpoints: ``apeloop train-genpose``; the default is ``baselines/genpose/checkpoints/<category>.pt``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from baselines.common import checkpoint_path
from baselines.genpose.edm import SAMPLERS, sample, to_pose
from baselines.genpose.network import GenPoseNet
from dicart.estimator import to_estimate
from dicart.frames import model_rotation
from dicart.model import point_normals
from harness.contract import CATEGORIES, ArticulationEstimate, CategorySpec, Observation
from harness.contract.estimator import Estimator, EstimatorError, check_flag
from harness.contract.geometry import make_pose

CHECKPOINTS = Path(__file__).parent / "checkpoints"
MAX_SAMPLES = 64


def consensus(rot: np.ndarray, keep: float) -> np.ndarray:
    """Indices of the ``keep`` share (at least one) of candidates whose root rotations (H, 3, 3)
    agree most with the others: ranked by the median chordal distance to the other candidates,
    so a few far-off candidates neither pass nor pull the ranking (as a mean would)."""
    dist = np.linalg.norm(rot[:, None] - rot[None], axis=(2, 3))  # (H, H)
    score = np.array([np.median(np.delete(row, i)) for i, row in enumerate(dist)]) if len(rot) > 1 else np.zeros(1)
    n = max(1, round(keep * len(rot)))
    return np.argsort(score, kind="stable")[:n]


class GenPoseEstimator(Estimator):
    """See the module doc.

    Args:
        checkpoint: A ``train-genpose`` model (default: the shipped one of the category).
        samples: Candidates drawn per observation.
        steps: Noise levels of the sampler.
        sampler: ``ode`` (probability-flow ODE, Heun) or ``sde`` (reverse SDE, Euler-Maruyama).
        keep: Share of the candidates aggregated (those that agree most).
        coupling: ``on`` (children from the parent pose and the joints) or ``off`` (every part's own sample).
        seed: Mixed with the episode seed.
        upright: Level the estimate (the root's z onto the world's up, from the camera's
            extrinsics; positions kept): the objects stand on the table. ``false``: the raw estimate.
    """

    def __init__(
        self,
        checkpoint: str | None = None,
        samples: int = 8,
        steps: int = 18,
        sampler: str = "ode",
        keep: float = 0.6,
        coupling: str = "on",
        seed: int = 0,
        upright: bool = True,
    ) -> None:
        if sampler not in SAMPLERS:
            raise EstimatorError(f"genpose: sampler must be one of {SAMPLERS}, got {sampler!r}")
        if not 1 <= int(samples) <= MAX_SAMPLES or int(steps) < 1:
            raise EstimatorError(f"genpose: need 1 <= samples <= {MAX_SAMPLES} and steps >= 1")
        if not 0.0 < float(keep) <= 1.0:
            raise EstimatorError(f"genpose: keep must lie in (0, 1], got {keep!r}")
        if coupling not in ("on", "off"):
            raise EstimatorError(f"genpose: coupling must be 'on' or 'off', got {coupling!r}")
        self.checkpoint, self.samples, self.steps = checkpoint, int(samples), int(steps)
        self.sampler, self.keep, self.coupling, self.seed = sampler, float(keep), coupling, int(seed)
        self.upright = check_flag("genpose", "upright", upright)
        self._nets: dict[str, GenPoseNet] = {}
        self._gen = torch.Generator().manual_seed(self.seed)

    def _net(self, spec: CategorySpec) -> GenPoseNet:
        if spec.name not in self._nets:
            from baselines.genpose.train import GenPoseCheckpointError, load_checkpoint

            path = checkpoint_path("genpose", self.checkpoint, CHECKPOINTS, spec.name)
            try:
                net, config, _ = load_checkpoint(path)
            except GenPoseCheckpointError as exc:
                raise EstimatorError(f"genpose: {exc}") from exc
            if config.category != spec.name or net.n_parts - 1 not in spec.child_counts:
                raise EstimatorError(
                    f"genpose: {path} is a {config.category!r} model; this observation is a {spec.name!r}"
                )
            self._nets[spec.name] = net
        return self._nets[spec.name]

    def prepare(self, category: str) -> None:
        if category not in CATEGORIES:
            raise EstimatorError(f"genpose: unknown category {category!r}; known: {CATEGORIES.names()}")
        self._net(CATEGORIES.get(category))

    def reset(self, seed: int) -> None:
        self._gen = torch.Generator().manual_seed(self.seed * 1_000_003 + seed)

    @torch.no_grad()
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        t0 = time.perf_counter()
        if obs.category not in CATEGORIES:
            raise EstimatorError(f"genpose: unknown category {obs.category!r}; known: {CATEGORIES.names()}")
        spec = CATEGORIES.get(obs.category)
        net = self._net(spec)
        pts = np.asarray(obs.points, dtype=np.float64)
        if len(pts) == 0:
            raise EstimatorError("genpose: empty point cloud")
        dc = net.dicart.config
        frame = model_rotation(net.frame, obs.extrinsics)  # camera -> model frame
        pts = pts @ frame.T
        centroid = pts.mean(axis=0)
        x = torch.tensor(pts - centroid, dtype=torch.float32)[None]
        normals = point_normals(torch.tensor(pts, dtype=torch.float32)[None]) if dc.normals else None
        memory, g = net.condition(x, normals)
        h = self.samples
        poses = sample(
            net.sampling_denoiser(memory, g),  # net.denoise, the point memory's projections computed once
            (h, net.n_parts),
            self.steps,
            self.sampler,
            self._gen,
        )
        rot, trans = to_pose(poses.double().numpy())  # (H, P, 3, 3), (H, P, 3)
        chosen = consensus(rot[:, 0], self.keep)
        kin = {k: v.numpy().astype(np.float64) for k, v in net.dicart.kinematics(g).items()}  # (1, J, ...): one cloud
        parts, joints = to_estimate(spec, rot[chosen], trans[chosen], kin, centroid, dc.axis_frame, self.coupling)
        back = make_pose(frame.T, np.zeros(3))  # model -> camera frame
        est = ArticulationEstimate(
            obs.category,
            tuple(p.transformed(back) for p in parts),
            tuple(j.transformed(back) for j in joints),
            {"samples": h, "kept": len(chosen)},
        )
        est = est.leveled(obs.up) if self.upright else est
        return dataclasses.replace(est, diagnostics={"latency_s": time.perf_counter() - t0, **est.diagnostics})
