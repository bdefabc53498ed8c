"""Training data for DICArt, rendered from apeloop's own tasks.

``apeloop gen-data --category drawer --split train --samples N --out DIR`` renders N samples:
random instances of the split, object poses, joint states and camera poses exactly as the task
draws them (each sample is one seeded reset of the category's task), optionally with depth
noise. Each sample keeps the masked object point cloud the task's ``observe_labelled()`` gives
(the observation evaluation hands an estimator; camera frame), its per-point part labels and
the ground truth in the camera frame: part poses, extents, joint axes, pivots and states, and
the camera's extrinsics.

Samples are written in shards ``shard_00000.npz`` (compressed) of ``shard_size`` samples; a
shard is written to a temporary name and renamed when complete, so an interrupted run resumes
by skipping finished shards. Sample ``k`` of a split uses the seed :func:`sample_seed`
(``SEED_BASE[split] + k``, plus the family's :data:`FAMILY_SEED_OFFSET` for a family split such
as ``varied/train``); its noise choice draws from ``default_rng([seed, 5])``, its cloud from
``default_rng([seed, 6])``.

Every sample carries the category's largest layout (:attr:`~harness.contract.CategorySpec.parts`,
for a drawer a body and four drawers): an object with fewer children has its missing slots
padded (:func:`pad_parts`: the root's pose, zero extents, axes, pivots and states) and marked
absent in ``present``. Datasets written before the mask load as fully present.

This module needs neither torch nor the task package at import time: the task is reached
through the registry (:data:`harness.contract.TASKS`) in the worker that renders.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dicart.errors import DataError
from harness.contract import CATEGORIES, TASKS

SEED_BASE = {"train": 100_000_000, "val": 200_000_000, "test": 300_000_000}
"""Seed of a split's sample 0."""

FAMILY_SEED_OFFSET = {"": 0, "varied": 50_000_000}
"""Added to a family split's seeds (``varied/train``), so its samples draw other object and camera
poses than the classic split's samples of the same index."""

NOISE_STREAM, POINTS_STREAM = 5, 6
"""Streams of a sample's seed: whether it is noisy, and the resampling of its point cloud."""


@dataclasses.dataclass(frozen=True)
class GenConfig:
    """A data-generation job.

    Attributes:
        category: A registered category (``drawer``, ``laptop``).
        split: Instance split the samples come from.
        samples: Number of samples.
        shard_size: Samples per shard file.
        n_points: Points per cloud.
        noise_fraction: Fraction of samples rendered with the ``realistic`` depth noise.
        asset: A user object or collection (imported, ``apeloop.json``) to render instead of the
            split's procedural instances: each sample draws its object and scale from its seed as
            an episode does, through the same observation path; ``split`` then only names the
            seeds (``train`` for a real-train half, ``val`` for a real-val one).
    """

    category: str
    split: str
    samples: int
    shard_size: int = 500
    n_points: int = 1024
    noise_fraction: float = 0.5
    asset: str | None = None

    def __post_init__(self) -> None:
        if self.category not in CATEGORIES:
            raise DataError(f"unknown category {self.category!r}; choose one of {CATEGORIES.names()}")
        family, _, base = self.split.rpartition("/")
        if base not in SEED_BASE or family not in FAMILY_SEED_OFFSET:
            choices = [f"{f}/{b}" if f else b for f in FAMILY_SEED_OFFSET for b in SEED_BASE]
            raise DataError(f"unknown split {self.split!r}; choose one of {choices}")
        if self.samples < 1 or self.shard_size < 1 or self.n_points < 1:
            raise DataError("samples, shard_size and n_points must be >= 1")
        if not 0.0 <= self.noise_fraction <= 1.0:
            raise DataError(f"noise_fraction must lie in [0, 1], got {self.noise_fraction}")
        if self.asset is not None:
            if family:
                raise DataError(f"--asset renders the objects given; a family split ({self.split!r}) names none")
            object.__setattr__(self, "asset", str(Path(self.asset).resolve()))

    def sample_seed(self, k: int) -> int:
        """The task seed of sample ``k``."""
        family, _, base = self.split.rpartition("/")
        return SEED_BASE[base] + FAMILY_SEED_OFFSET[family] + k

    @property
    def n_shards(self) -> int:
        """Shard files of the dataset (the last one may hold fewer samples)."""
        return -(-self.samples // self.shard_size)


def _render_shard(config: GenConfig, shard: int) -> dict[str, np.ndarray]:
    """The samples of one shard, as the arrays :func:`load_dataset` documents."""
    import gymnasium as gym

    spec = CATEGORIES.get(config.category)
    task_id, n_parts = spec.task_id, len(spec.parts)
    TASKS.get(task_id)  # importing the task's class registers it with Gymnasium
    envs: dict[str, Any] = {}
    lo, hi = shard * config.shard_size, min(config.samples, (shard + 1) * config.shard_size)
    out: dict[str, list[Any]] = {
        k: []
        for k in ("points", "labels", "poses", "extents", "axes", "pivots", "states", "extrinsics", "seeds", "noisy")
    }
    instances: list[str] = []
    for k in range(lo, hi):
        seed = config.sample_seed(k)
        noisy = bool(np.random.default_rng([seed, NOISE_STREAM]).random() < config.noise_fraction)
        preset = "realistic" if noisy else "none"
        if preset not in envs:
            where: dict[str, Any] = {"split": config.split} if config.asset is None else {"asset": config.asset}
            envs[preset] = gym.make(task_id, obs_mode="none", depth_noise=preset, **where)
        env = envs[preset]
        env.reset(seed=seed)
        base = env.unwrapped
        cap = base.capture()
        rng = np.random.default_rng([seed, POINTS_STREAM])
        obs, labels = base.observe_labelled(capture=cap, n_points=config.n_points, rng=rng)
        gt = base.ground_truth().transformed(cap.extrinsics)
        out["points"].append(np.asarray(obs.points, dtype=np.float32))
        out["labels"].append(np.asarray(labels, dtype=np.int16))
        out["poses"].append(np.stack([p.pose for p in gt.parts]).astype(np.float32))
        out["extents"].append(np.stack([p.extents for p in gt.parts]).astype(np.float32))
        out["axes"].append(np.stack([j.axis for j in gt.joints]).astype(np.float32))
        out["pivots"].append(np.stack([j.pivot for j in gt.joints]).astype(np.float32))
        out["states"].append(np.array([j.state for j in gt.joints], dtype=np.float32))
        out["extrinsics"].append(np.asarray(obs.extrinsics, dtype=np.float64))
        out["seeds"].append(seed)
        out["noisy"].append(noisy)
        instances.append(base.instance_id)
    for env in envs.values():
        env.close()
    # objects of one split may differ in their part counts: each sample is padded on its own
    padded = [pad_parts({k: out[k][i][None] for k in PART_KEYS}, n_parts) for i in range(len(out["seeds"]))]
    arrays = {k: np.asarray(v) for k, v in out.items() if k not in PART_KEYS}
    arrays["instances"] = np.asarray(instances, dtype=str)
    return arrays | {k: np.concatenate([d[k] for d in padded]) for k in (*PART_KEYS, "present")}


PART_KEYS = ("poses", "extents", "axes", "pivots", "states")
"""The arrays with a part (poses, extents: P) or a joint (axes, pivots, states: P - 1) axis."""


def pad_parts(data: dict[str, np.ndarray], n_parts: int) -> dict[str, np.ndarray]:
    """``data`` (the :func:`load_dataset` arrays) with its part axis padded to ``n_parts``: a
    missing slot has the root's pose, zero extents, axis, pivot and state, and ``present``
    (N, n_parts) False. Without a ``present`` array every given part counts as present.

    Raises:
        DataError: the data holds more parts than ``n_parts``.
    """
    n, p = data["poses"].shape[:2]
    if p > n_parts:
        raise DataError(f"{p}-part samples do not fit a {n_parts}-part layout")
    present = data.get("present", np.ones((n, p), dtype=bool))
    out = dict(data)
    extra = n_parts - p
    if extra:
        root = data["poses"][:, :1]
        out["poses"] = np.concatenate([data["poses"], np.repeat(root, extra, axis=1)], axis=1)
        for key in PART_KEYS[1:]:  # every part or joint array but the poses
            v = data[key]
            out[key] = np.concatenate([v, np.zeros((n, extra, *v.shape[2:]), dtype=v.dtype)], axis=1)
        present = np.concatenate([present, np.zeros((n, extra), dtype=bool)], axis=1)
    out["present"] = present
    return out


def _write_shard(args: tuple[GenConfig, int, str]) -> int:
    """Render and write one shard unless it exists (a pool job: config, shard, directory)."""
    config, shard, out = args
    path = Path(out) / f"shard_{shard:05d}.npz"
    if path.exists():
        return shard
    data = _render_shard(config, shard)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **data)  # type: ignore[arg-type]
    os.replace(tmp, path)
    return shard


def generate(
    config: GenConfig, out: Path, workers: int = 2, on_shard: Callable[[int, int], None] | None = None
) -> None:
    """Render the dataset into ``out`` with ``workers`` processes; resumes finished shards.

    Args:
        config: The job.
        out: Dataset directory; holds ``dataset.json`` (the job) and the shards.
        workers: Rendering processes (<= 1: in this process).
        on_shard: Called with (shards done, shards in all) after each shard.

    Raises:
        DataError: ``out`` holds another job's dataset.
    """
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "dataset.json"
    cfg = dataclasses.asdict(config)
    if meta.exists() and {"asset": None, **json.loads(meta.read_text())} != cfg:  # older files: no asset
        raise DataError(f"{out} holds another dataset ({meta.read_text().strip()}); use a new --out")
    meta.write_text(json.dumps(cfg, indent=2))
    todo = [s for s in range(config.n_shards) if not (out / f"shard_{s:05d}.npz").exists()]
    done = config.n_shards - len(todo)
    jobs = [(config, s, str(out)) for s in todo]
    if workers <= 1:
        for job in jobs:
            _write_shard(job)
            done += 1
            if on_shard:
                on_shard(done, config.n_shards)
        return
    with mp.get_context("spawn").Pool(workers) as pool:
        for _ in pool.imap_unordered(_write_shard, jobs):
            done += 1
            if on_shard:
                on_shard(done, config.n_shards)


def load_dataset(*directories: Path) -> dict[str, np.ndarray]:
    """All shards of one or more datasets concatenated, for N samples of M points, P parts,
    J = P - 1 joints (camera frame, metres): ``points`` (N, M, 3) float32, ``labels`` (N, M) int16
    part index, ``poses`` (N, P, 4, 4), ``extents`` (N, P, 3), ``axes`` and ``pivots`` (N, J, 3),
    ``states`` (N, J) (float32), ``present`` (N, P) bool (the root always; see :func:`pad_parts`),
    ``extrinsics`` (N, 4, 4) float64 world-to-camera (OpenCV), ``seeds`` (N,) int, ``noisy`` (N,)
    bool, ``instances`` (N,) str, the object each sample shows (``laptop/train/17``, ``urdf/10040``;
    left out when a shard from before it lacks it). Shards of different part counts are padded to
    the largest.

    Raises:
        DataError: a directory holds no finished shard.
    """
    loaded: list[dict[str, np.ndarray]] = []
    for directory in directories:
        shards = sorted(Path(directory).glob("shard_*.npz"))
        shards = [s for s in shards if not s.name.endswith(".tmp.npz")]
        if not shards:
            raise DataError(f"{directory}: no shards; run apeloop gen-data first")
        for s in shards:
            with np.load(s, allow_pickle=False) as z:
                loaded.append({k: z[k] for k in z.files})
    n_parts = max(d["poses"].shape[1] for d in loaded)
    loaded = [pad_parts(d, n_parts) for d in loaded]
    common = [k for k in loaded[0] if all(k in d for d in loaded)]  # shards from before ``instances`` lack it
    return {k: np.concatenate([d[k] for d in loaded]) for k in common}


def uniform_layout(data: dict[str, np.ndarray], where: str) -> dict[str, np.ndarray]:
    """``data`` without the slots that are absent in every sample, for users of one fixed layout
    (a model trained without ``slots``, the mean-pose statistics).

    Raises:
        DataError: the samples have different layouts (``where`` names the data).
    """
    keep = int(data["present"].any(axis=0).sum())
    if not data["present"][:, :keep].all():
        counts = sorted({int(n) - 1 for n in data["present"].sum(axis=1)})
        raise DataError(f"{where}: samples of several layouts ({counts} children); this needs a slots model")
    out = dict(data)
    for key in ("poses", "extents", "present"):
        out[key] = data[key][:, :keep]
    for key in ("axes", "pivots", "states"):
        out[key] = data[key][:, : keep - 1]
    return out
