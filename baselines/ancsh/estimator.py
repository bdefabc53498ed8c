"""A-NCSH as an apeloop estimator: ``--estimator ancsh[:variant=ancsh|npcs,checkpoint=PATH,seed=0,iterations=200]``.

For the observed points (camera frame) the network segments the parts and predicts every
point's NPCS and NAOCS coordinates and its joint votes (:mod:`baselines.ancsh.network`). Then,
as the paper describes:

1. per part, a RANSAC over Umeyama similarity fits between its points' NPCS and their camera
   positions gives the part's rotation, centre and scale (its box: the predicted normalised
   extents times that scale);
2. a RANSAC similarity fit of every point's NAOCS gives the object's articulation-aware frame;
   each joint's axis (the heat-weighted mean of its child's points' axis votes) and a point on
   it (the mean of the points' votes, each point moved along its unit vector to the axis by the
   distance its heat encodes) are read there and carried to the camera;
3. ``variant=ancsh`` (default): the part poses are refined together under the joints (a
   prismatic child keeps the root's rotation, a revolute one turns about its axis) by least
   squares over every part's RANSAC inliers; ``variant=npcs`` (the paper's NPCS ablation) keeps
   the independent per-part fits.

The joint state is the refined angle (revolute), or the child points' mean displacement along
the axis from where the NAOCS fit puts their closed state (prismatic). A part with fewer than
four points takes the root's fit. Checkpoints: ``train-ancsh`` (:mod:`baselines.ancsh.train`);
the default is ``baselines/ancsh/checkpoints/<category>.pt``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from baselines.ancsh.fit import Similarity, ransac_similarity, refine_with_joints
from baselines.ancsh.network import ANCSHNet
from baselines.ancsh.targets import HEAT_RADIUS
from baselines.common import checkpoint_path
from harness.contract import CATEGORIES, ArticulationEstimate, CategorySpec, Joint, Observation, Part
from harness.contract.estimator import Estimator, EstimatorError, check_flag

CHECKPOINTS = Path(__file__).parent / "checkpoints"
VARIANTS = ("ancsh", "npcs")


def _signed_angle(rel: np.ndarray, axis: np.ndarray) -> float:
    """The angle of the rotation ``rel`` about the unit ``axis`` (its rotation vector's component)."""
    return float(Rotation.from_matrix(rel).as_rotvec() @ axis)


class ANCSHEstimator(Estimator):
    """See the module doc.

    Args:
        variant: ``ancsh`` (joint-constrained refinement) or ``npcs`` (none).
        checkpoint: A ``train-ancsh`` model (default: the shipped one of the category).
        seed: RANSAC's seed, mixed with the episode's.
        iterations: RANSAC hypotheses per fit.
        threshold: RANSAC inlier distance, metres.
        upright: Level the estimate (the root's z onto the world's up, from the camera's
            extrinsics; positions kept): the objects stand on the table. ``false``: the raw estimate.
    """

    def __init__(
        self,
        variant: str = "ancsh",
        checkpoint: str | None = None,
        seed: int = 0,
        iterations: int = 200,
        threshold: float = 0.01,
        upright: bool = True,
    ) -> None:
        if variant not in VARIANTS:
            raise EstimatorError(f"ancsh: variant must be one of {VARIANTS}, got {variant!r}")
        if int(iterations) < 1 or not float(threshold) > 0:
            raise EstimatorError("ancsh: iterations must be >= 1 and threshold > 0")
        self.variant, self.checkpoint, self.seed = variant, checkpoint, int(seed)
        self.iterations, self.threshold = int(iterations), float(threshold)
        self.upright = check_flag("ancsh", "upright", upright)
        self._nets: dict[str, ANCSHNet] = {}
        self._rng = np.random.default_rng(self.seed)

    def _net(self, spec: CategorySpec) -> ANCSHNet:
        if spec.name not in self._nets:
            from baselines.ancsh.train import ANCSHCheckpointError, load_checkpoint

            path = checkpoint_path("ancsh", self.checkpoint, CHECKPOINTS, spec.name)
            try:
                net, config, _ = load_checkpoint(path)
            except ANCSHCheckpointError as exc:
                raise EstimatorError(f"ancsh: {exc}") from exc
            if config.category != spec.name or net.config.n_parts - 1 not in spec.child_counts:
                raise EstimatorError(
                    f"ancsh: {path} is a {config.category!r} model; this observation is a {spec.name!r}"
                )
            self._nets[spec.name] = net
        return self._nets[spec.name]

    def prepare(self, category: str) -> None:
        self._net(CATEGORIES.get(category))

    def reset(self, seed: int) -> None:
        self._rng = np.random.default_rng([self.seed, seed])

    @torch.no_grad()
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        t0 = time.perf_counter()
        spec = CATEGORIES.get(obs.category)
        net = self._net(spec)
        x = np.asarray(obs.points, dtype=np.float64)
        if len(x) < 8:
            raise EstimatorError(f"ancsh: {len(x)} points; at least 8 are needed")
        out = {
            k: v[0].numpy().astype(np.float64)
            for k, v in net(torch.tensor(x - x.mean(axis=0), dtype=torch.float32)[None]).items()
        }
        labels = out["seg"].argmax(-1)
        n_parts = net.config.n_parts  # the layout it was trained on: the category's first parts
        names = spec.layout(n_parts - 1)
        ys = [out["npcs"][labels == p, p] for p in range(n_parts)]
        xs = [x[labels == p] for p in range(n_parts)]
        fits = [
            ransac_similarity(y, xp, self._rng, self.threshold, self.iterations) for y, xp in zip(ys, xs, strict=True)
        ]
        frame = ransac_similarity(out["naocs"], x, self._rng, self.threshold, self.iterations)
        assert frame is not None  # len(x) >= 8
        root = frame if fits[0] is None else fits[0]
        if fits[0] is None:  # too few root points: the root takes the object's NAOCS fit
            ys[0], xs[0] = out["naocs"], x
        for p in range(1, n_parts):
            if fits[p] is None:  # an unseen part takes the root's fit
                ys[p], xs[p] = ys[0], xs[0]
        parts: list[Similarity] = [root if f is None else f for f in fits]
        axes, pivots, states = self._joints(spec, n_parts - 1, out, labels, x, frame, parts)
        if self.variant == "ancsh":
            axes_root = axes @ parts[0].rotation  # (J, 3): R_root^T u per row
            parts, refined = refine_with_joints(parts, ys, xs, spec.joint_type, axes_root, states)
            if spec.joint_type == "revolute":
                states = refined
                axes = axes_root @ parts[0].rotation.T
        estimate_parts = []
        for name, p, f in zip(names, range(n_parts), parts, strict=True):
            pose = np.eye(4)
            pose[:3, :3], pose[:3, 3] = f.rotation, f.translation
            estimate_parts.append(Part(name, pose, out["ext_n"][p] * f.scale))
        joints = tuple(
            Joint(names[0], child, spec.joint_type, axes[j], pivots[j], float(states[j]), np.array(spec.joint_limits))
            for j, child in enumerate(names[1:])
        )
        diagnostics = {"variant": self.variant, "points": [int((labels == p).sum()) for p in range(n_parts)]}
        est = ArticulationEstimate(obs.category, tuple(estimate_parts), joints, diagnostics)
        est = est.leveled(obs.up) if self.upright else est
        return dataclasses.replace(est, diagnostics={"latency_s": time.perf_counter() - t0, **est.diagnostics})

    def _joints(
        self,
        spec: CategorySpec,
        n_joints: int,
        out: dict[str, np.ndarray],
        labels: np.ndarray,
        x: np.ndarray,
        frame: Similarity,
        parts: list[Similarity],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Axes, pivots (J, 3) and states (J,) in the camera frame from the NAOCS votes (module doc, step 2)."""
        axes, pivots, states = np.zeros((n_joints, 3)), np.zeros((n_joints, 3)), np.zeros(n_joints)
        for j in range(n_joints):
            on = labels == j + 1
            if on.sum() < 4:  # the child unseen: every point votes, by its heat
                on = np.ones(len(x), dtype=bool)
            heat = out["heat"][on, j] + 1e-6
            axis_n = (heat[:, None] * out["axis"][on, j]).sum(axis=0)
            axis_n /= max(np.linalg.norm(axis_n), 1e-9)
            votes = out["naocs"][on] + out["unitvec"][on, j] * ((1.0 - out["heat"][on, j]) * HEAT_RADIUS)[:, None]
            pivot_n = (heat[:, None] * votes).sum(axis=0) / heat.sum()
            axes[j] = frame.rotation @ axis_n
            pivots[j] = frame.apply(pivot_n[None])[0]
            if spec.joint_type == "revolute":
                states[j] = _signed_angle(parts[0].rotation.T @ parts[j + 1].rotation, parts[0].rotation.T @ axes[j])
            else:
                closed = frame.apply(out["naocs"][on])
                states[j] = float(np.mean((x[on] - closed) @ axes[j]))
        return axes, pivots, states
