"""DICArt as an apeloop estimator:
``--estimator dicart[:steps=100,hypotheses=1,reverse=flow,tau=1,coupling=on,checkpoint=PATH,seed=0]``.

This module only translates between the data contract and the model: the observation's point
cloud becomes the network's input, the decoded tokens and the kinematic heads become an
:class:`~harness.contract.ArticulationEstimate` (:func:`to_estimate`). What a category is made
of (its parts, root first, the joint type and the state limits) comes from its
:class:`~harness.contract.CategorySpec`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from dicart.checkpoint import DEFAULT_STEPS, TrainConfig
from dicart.errors import DICArtError, DICArtEstimatorError
from dicart.frames import model_rotation
from dicart.model import (
    REVERSE_PROCESSES,
    DICArtNet,
    DiscreteDiffusion,
    PoseTokenizer,
    child_count,
    couple,
    load_network,
    point_normals,
    signed_angle,
)
from dicart.model.fast_denoise import CachedDenoiser
from dicart.model.kinematics import HEAD_KEYS
from harness.contract import CATEGORIES, ArticulationEstimate, CategorySpec, Estimator, Joint, Observation, Part
from harness.contract.estimator import check_flag
from harness.contract.geometry import chordal_mean, make_pose

CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"
"""The shipped checkpoints, ``<category>.pt``."""
MAX_HYPOTHESES = 64
"""More samples per observation than this is refused: on a 2-core CPU one estimate with 256
hypotheses took 81 s (0.95 GB), far beyond an episode's watchdog."""


def to_estimate(
    spec: CategorySpec,
    rot: np.ndarray,
    trans: np.ndarray,
    kin: dict[str, np.ndarray],
    centroid: np.ndarray,
    axis_frame: str = "parent",
    coupling: str = "on",
) -> tuple[tuple[Part, ...], tuple[Joint, ...]]:
    """Parts and joints (camera frame) of H decoded hypotheses.

    Every part's pose is the mean of its hypotheses: :func:`~harness.contract.geometry.chordal_mean` of the rotations,
    the mean translation, plus the centroid. A joint's axis is the axis head's (turned by the
    parent's rotation for ``axis_frame="parent"``), its pivot the pivot head's plus the
    centroid; its state is the slide head's (prismatic) or the signed angle of the motion axis
    (made perpendicular to the axis) from the rest direction (revolute). With ``coupling="on"``
    a child's pose is :func:`~dicart.model.kinematics.couple` of the parent pose and its joint
    (prismatic: the parent's rotation; translation t_parent + R_parent (state u_parent +
    rest_offset)); with ``"off"`` it is the child's own diffused pose.

    Args:
        spec: The category.
        rot: (H, P, 3, 3) part rotations per hypothesis.
        trans: (H, P, 3) part translations relative to the centroid, metres.
        kin: The kinematic heads per hypothesis (:meth:`DICArtNet.kinematics`): ``axis``,
            ``pivot`` (relative to the centroid), ``motion``, ``rest_dir``, ``rest_offset``
            (H, J, 3); ``slide`` (H, J); ``extents`` (H, P, 3); averaged over hypotheses.
        centroid: (3,) the cloud's centroid, camera frame, metres.
        axis_frame: Frame of the axis head, ``parent`` or ``camera``.
        coupling: ``on`` or ``off``.

    Returns:
        The parts (root first) and the joints, in the category's order.
    """
    kin = {k: v.mean(axis=0) for k, v in kin.items()}  # (J, ...) averaged over hypotheses
    names, kind = spec.layout(rot.shape[1] - 1), spec.joint_type
    poses = [make_pose(chordal_mean(rot[:, p]), trans[:, p].mean(axis=0) + centroid) for p in range(len(names))]
    joints, parts = [], [Part(names[0], poses[0], kin["extents"][0])]
    for j, child in enumerate(names[1:]):
        u = kin["axis"][j]
        if axis_frame == "parent":  # the head predicts the direction in the parent's frame
            u = poses[0][:3, :3] @ u
        u = u / np.linalg.norm(u)
        q = kin["pivot"][j] + centroid
        if kind == "revolute":
            b = kin["motion"][j] - (kin["motion"][j] @ u) * u
            state = signed_angle(poses[0][:3, :3] @ kin["rest_dir"][j], b / max(np.linalg.norm(b), 1e-9), u)
        else:
            state = float(kin["slide"][j])
        child_pose = couple(poses[0], kind, u, q, state, kin["rest_offset"][j]) if coupling == "on" else poses[j + 1]
        parts.append(Part(child, child_pose, kin["extents"][j + 1]))
        joints.append(Joint(names[0], child, kind, u, q, state, np.array(spec.joint_limits)))
    return tuple(parts), tuple(joints)


def _keep_children(key: str, head: np.ndarray, k: int) -> np.ndarray:
    """A kinematic head's output (H, ...) for the root and the first ``k`` children only."""
    if key == "extents":  # per part
        return head[:, : k + 1]
    return head[:, :k] if key in HEAD_KEYS else head


@dataclasses.dataclass(frozen=True)
class LoadedModel:
    """A category's network (in eval mode) with its training configuration, tokenizer and
    diffusion process."""

    net: DICArtNet
    config: TrainConfig
    tokenizer: PoseTokenizer
    diffusion: DiscreteDiffusion


@dataclasses.dataclass(frozen=True)
class Encoded:
    """One observation as the reverse process needs it (:meth:`DICArtEstimator.encode`)."""

    spec: CategorySpec
    model: LoadedModel
    frame: np.ndarray
    """(3, 3) camera -> model frame."""
    centroid: np.ndarray
    """(3,) the cloud's centroid, model frame."""
    f: torch.Tensor
    g: torch.Tensor
    memory: torch.Tensor


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class DICArtEstimator(Estimator):
    """Discrete-diffusion articulated pose estimation from the observed point cloud.

    Args:
        checkpoint: Model file; default ``dicart/checkpoints/<category>.pt``.
        steps: Reverse diffusion steps (at most the checkpoint's T; default :data:`DEFAULT_STEPS`).
        hypotheses: Samples per observation, aggregated (rotation mean on SO(3), mean translation).
        reverse: ``flow`` (the flow decider, routing by confidence), ``commit`` (the paper's
            equations as written: under [MASK] noise an argmax commitment) or ``vanilla``
            (D3PM posterior step); see :mod:`dicart.model.diffusion`.
        tau: ``flow``: scale of the Gumbel noise on the routing confidences (0: deterministic).
        coupling: ``on`` (children from parent pose + joint) or ``off`` (independent parts).
        seed: Mixed with the episode seed.
        upright: Level the estimate (the root's z onto the world's up, from the camera's
            extrinsics; positions kept): the objects stand on the table. ``false``: the raw estimate.

    Raises:
        DICArtEstimatorError: an option out of range (here), or an unusable checkpoint, an
            unknown category or an empty cloud (in :meth:`estimate`).
    """

    def __init__(
        self,
        checkpoint: str | None = None,
        steps: int = DEFAULT_STEPS,
        hypotheses: int = 1,
        reverse: str = "flow",
        tau: float = 1.0,
        coupling: str = "on",
        seed: int = 0,
        upright: bool = True,
    ) -> None:
        if reverse not in REVERSE_PROCESSES:
            raise DICArtEstimatorError(f"dicart: reverse must be one of {REVERSE_PROCESSES}, got {reverse!r}")
        if not 0.0 <= float(tau) < float("inf"):
            raise DICArtEstimatorError(f"dicart: tau must be a finite number >= 0, got {tau!r}")
        if coupling not in ("on", "off"):
            raise DICArtEstimatorError(f"dicart: coupling must be 'on' or 'off', got {coupling!r}")
        if steps < 1 or hypotheses < 1:
            raise DICArtEstimatorError("dicart: steps and hypotheses must be >= 1")
        if hypotheses > MAX_HYPOTHESES:
            raise DICArtEstimatorError(f"dicart: hypotheses must be <= {MAX_HYPOTHESES}, got {hypotheses}")
        self.checkpoint, self.steps, self.hypotheses = checkpoint, int(steps), int(hypotheses)
        self.reverse, self.tau, self.coupling, self.seed = reverse, float(tau), coupling, int(seed)
        self.upright = check_flag("dicart", "upright", upright)
        paths = [Path(checkpoint)] if checkpoint else sorted(CHECKPOINT_DIR.glob("*.pt"))
        # provenance: which weights produced a run's estimates
        self.checkpoint_sha256 = ",".join(f"{p.name}={_sha256(p)[:16]}" for p in paths if p.is_file())
        self._models: dict[str, LoadedModel] = {}
        self._gen = torch.Generator().manual_seed(self.seed)

    def prepare(self, category: str) -> None:
        """Load and check the category's checkpoint now, so a missing, corrupt or mismatched one
        fails the run before its first episode."""
        if category not in CATEGORIES:
            raise DICArtEstimatorError(f"dicart: unknown category {category!r}; known: {CATEGORIES.names()}")
        self._model(CATEGORIES.get(category))

    def reset(self, seed: int) -> None:
        self._gen = torch.Generator().manual_seed(self.seed * 1_000_003 + seed)

    def _model(self, spec: CategorySpec) -> LoadedModel:
        """The category's model, loaded on first use."""
        if spec.name not in self._models:
            path = Path(self.checkpoint) if self.checkpoint else CHECKPOINT_DIR / f"{spec.name}.pt"
            try:
                net, ckpt = load_network(path, spec.name)
            except DICArtError as exc:
                raise DICArtEstimatorError(
                    f"dicart: {exc}; train one with `apeloop train --category {spec.name}`"
                ) from exc
            if net.config.n_parts - 1 not in spec.child_counts:
                raise DICArtEstimatorError(
                    f"dicart: {path} estimates {net.config.n_parts} parts, no layout of a {spec.name} "
                    f"(1 + {spec.counts})"
                )
            net.eval()
            cfg = ckpt.train
            if self.steps > cfg.steps:  # it would run T steps and record another number
                raise DICArtEstimatorError(
                    f"dicart: steps must be at most {path}'s T = {cfg.steps} reverse steps, got {self.steps}"
                )
            if self.reverse == "flow" and not cfg.score_clean:
                raise DICArtEstimatorError(
                    f"dicart: {path} was trained without score_clean, so its predictions at decoded "
                    "positions, which flow's routing reads, were never trained; use reverse=commit "
                    "(what such checkpoints ran) or retrain"
                )
            self._models[spec.name] = LoadedModel(
                net,
                cfg,
                PoseTokenizer(cfg.bins, cfg.trans_range),
                DiscreteDiffusion(cfg.bins, cfg.steps, cfg.uniform_mix),
            )
        return self._models[spec.name]

    @torch.no_grad()
    def encode(self, obs: Observation) -> Encoded:
        """The observation's cloud in the model's frame and the network's per-observation work."""
        if obs.category not in CATEGORIES:
            raise DICArtEstimatorError(f"dicart: unknown category {obs.category!r}; known: {CATEGORIES.names()}")
        spec: CategorySpec = CATEGORIES.get(obs.category)
        m = self._model(spec)
        net, h = m.net, self.hypotheses
        pts = np.asarray(obs.points, dtype=np.float64)
        if len(pts) == 0:
            raise DICArtEstimatorError("dicart: empty point cloud")
        frame = model_rotation(m.config.frame, obs.extrinsics)  # camera -> model frame
        pts = pts @ frame.T
        centroid = pts.mean(axis=0)
        x = torch.tensor(pts - centroid, dtype=torch.float32)[None].expand(h, -1, -1)  # (H, N, 3)
        normals = point_normals(torch.tensor(pts, dtype=torch.float32)[None]) if net.config.normals else None
        f, g = net.features(x, None if normals is None else normals.expand(h, -1, -1))
        return Encoded(spec, m, frame, centroid, f, g, net.memory(f))

    @torch.no_grad()
    def sample(
        self, enc: Encoded, on_step: Callable[[int, torch.Tensor, torch.Tensor, torch.Tensor], None] | None = None
    ) -> torch.Tensor:
        """The reverse process's per-token x0 distributions (H, L, K) (``on_step``: see
        :meth:`~dicart.model.diffusion.DiscreteDiffusion.sample`)."""
        m = enc.model
        _, probs = m.diffusion.sample(
            CachedDenoiser(m.net, enc.memory, enc.g),  # net.denoise, with the per-observation work done once
            self.hypotheses,
            m.net.n_tokens,
            self.reverse,
            min(self.steps, m.config.steps),
            self._gen,
            self.tau,
            on_step,
        )
        return probs

    @torch.no_grad()
    def decode(self, enc: Encoded, probs: torch.Tensor, obs: Observation) -> ArticulationEstimate:
        """The estimate (camera frame) from the per-token distributions ``probs`` (H, L, K)."""
        m, spec, net = enc.model, enc.spec, enc.model.net
        rot, trans = m.tokenizer.decode_probs(probs.numpy())  # (H, P, 3, 3), (H, P, 3)
        kin = {k: v.numpy() for k, v in net.kinematics(enc.g).items()}  # (H, J, ...)
        meta: dict[str, object] = {"hypotheses": self.hypotheses, "reverse_steps": min(self.steps, m.config.steps)}
        if net.config.slots:  # keep the children the network sees
            p_child = net.presence(enc.f[:1]).numpy()[0]  # (J,): every hypothesis reads the same cloud
            k = child_count(p_child, spec.child_counts)
            rot, trans = rot[:, : k + 1], trans[:, : k + 1]
            kin = {key: _keep_children(key, v, k) for key, v in kin.items()}
            meta["presence"] = [round(float(q), 4) for q in p_child]
        parts, joints = to_estimate(spec, rot, trans, kin, enc.centroid, net.config.axis_frame, self.coupling)
        back = make_pose(enc.frame.T, np.zeros(3))  # model -> camera frame
        est = ArticulationEstimate(
            obs.category,
            tuple(p.transformed(back) for p in parts),
            tuple(j.transformed(back) for j in joints),
            meta,
        )
        return est.leveled(obs.up) if self.upright else est

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        t0 = time.perf_counter()
        enc = self.encode(obs)
        est = self.decode(enc, self.sample(enc), obs)
        return dataclasses.replace(est, diagnostics={"latency_s": time.perf_counter() - t0, **est.diagnostics})
