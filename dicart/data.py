"""Training data for DICArt, rendered from apeloop's own tasks.

``apeloop gen-data --category drawer --split train --samples N --out DIR`` renders N samples:
random instances of the split, object poses, joint states and camera poses exactly as the task
draws them (each sample is one seeded task reset), optionally with depth noise. Each sample
keeps the masked object point cloud (camera frame), per-point part labels and the ground truth
in the camera frame: part poses, extents, joint axes, pivots and states.

Samples are written in shards ``shard_00000.npz`` (compressed) of ``shard_size`` samples; a
shard is written to a temporary name and renamed when complete, so an interrupted run resumes
by skipping finished shards. Sample ``k`` of a split uses the seed ``SEED_BASE[split] + k``.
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

TASK_OF = {"drawer": "OpenDrawer-v1", "laptop": "OpenLaptop-v1"}
SEED_BASE = {"train": 100_000_000, "val": 200_000_000, "test": 300_000_000}


class DataError(ValueError):
    """Bad data-generation arguments or an unreadable dataset."""


@dataclasses.dataclass(frozen=True)
class GenConfig:
    """A data-generation job.

    Attributes:
        category: ``drawer`` or ``laptop``.
        split: Instance split the samples come from.
        samples: Number of samples.
        shard_size: Samples per shard file.
        n_points: Points per cloud.
        noise_fraction: Fraction of samples rendered with the ``realistic`` depth noise.
    """

    category: str
    split: str
    samples: int
    shard_size: int = 500
    n_points: int = 1024
    noise_fraction: float = 0.5

    def __post_init__(self) -> None:
        if self.category not in TASK_OF:
            raise DataError(f"unknown category {self.category!r}; choose one of {sorted(TASK_OF)}")
        if self.split not in SEED_BASE:
            raise DataError(f"unknown split {self.split!r}; choose one of {sorted(SEED_BASE)}")
        if self.samples < 1 or self.shard_size < 1:
            raise DataError("samples and shard_size must be >= 1")

    @property
    def n_shards(self) -> int:
        return -(-self.samples // self.shard_size)


def _render_shard(config: GenConfig, shard: int) -> dict[str, np.ndarray]:
    import gymnasium as gym

    import tasks  # noqa: F401
    from tasks.points import object_points

    envs: dict[str, Any] = {}
    lo, hi = shard * config.shard_size, min(config.samples, (shard + 1) * config.shard_size)
    out: dict[str, list[Any]] = {
        k: [] for k in ("points", "labels", "poses", "extents", "axes", "pivots", "states", "seeds", "noisy")
    }
    for k in range(lo, hi):
        seed = SEED_BASE[config.split] + k
        noisy = bool(np.random.default_rng([seed, 5]).random() < config.noise_fraction)
        preset = "realistic" if noisy else "none"
        if preset not in envs:
            envs[preset] = gym.make(TASK_OF[config.category], obs_mode="none", split=config.split, depth_noise=preset)
        env = envs[preset]
        env.reset(seed=seed)
        base = env.unwrapped
        cap = base.capture()
        pc = object_points(
            cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng([seed, 6]), config.n_points
        )
        gt = base.ground_truth().transformed(cap.extrinsics)
        out["points"].append(pc.points)
        out["labels"].append(pc.labels)
        out["poses"].append(np.stack([p.pose for p in gt.parts]).astype(np.float32))
        out["extents"].append(np.stack([p.extents for p in gt.parts]).astype(np.float32))
        out["axes"].append(np.stack([j.axis for j in gt.joints]).astype(np.float32))
        out["pivots"].append(np.stack([j.pivot for j in gt.joints]).astype(np.float32))
        out["states"].append(np.array([j.state for j in gt.joints], dtype=np.float32))
        out["seeds"].append(seed)
        out["noisy"].append(noisy)
    for env in envs.values():
        env.close()
    return {k: np.asarray(v) for k, v in out.items()}


def _write_shard(args: tuple[GenConfig, int, str]) -> int:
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
    """Render the dataset into ``out`` with ``workers`` processes; resumes finished shards."""
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "dataset.json"
    cfg = dataclasses.asdict(config)
    if meta.exists() and json.loads(meta.read_text()) != cfg:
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


def load_dataset(directory: Path) -> dict[str, np.ndarray]:
    """All shards of a dataset concatenated: points (N, P, 3), labels (N, P), poses (N, K, 4, 4),
    extents (N, K, 3), axes/pivots (N, J, 3), states (N, J), seeds (N,), noisy (N,)."""
    shards = sorted(Path(directory).glob("shard_*.npz"))
    shards = [s for s in shards if not s.name.endswith(".tmp.npz")]
    if not shards:
        raise DataError(f"{directory}: no shards; run apeloop gen-data first")
    parts: dict[str, list[np.ndarray]] = {}
    for s in shards:
        with np.load(s, allow_pickle=False) as z:
            for k in z.files:
                parts.setdefault(k, []).append(z[k])
    return {k: np.concatenate(v) for k, v in parts.items()}
