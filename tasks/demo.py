"""A first look at the tasks: seeded episodes rendered to depth, points and ground truth.

Writes, per task, ``<task>/episode_<seed>.png`` (depth beside part labels) and one
``summary.json`` with the instance, target part, point counts, visible ratios and ground-truth
joints of every episode.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import tasks
import tasks.envs  # registers the tasks with Gymnasium
from tasks.points import object_points, visible_ratios


def _image(depth: np.ndarray, labels: np.ndarray) -> np.ndarray:
    valid = depth > 0
    d = np.zeros(depth.shape, dtype=np.uint8)
    if valid.any():
        lo, hi = depth[valid].min(), depth[valid].max()
        d[valid] = (255 - 200 * (depth[valid] - lo) / max(hi - lo, 1e-6)).astype(np.uint8)
    palette = np.array([[0, 0, 0], [200, 120, 60], [60, 160, 220], [90, 200, 90], [220, 80, 160]], dtype=np.uint8)
    lab = palette[np.clip(labels + 1, 0, len(palette) - 1)]
    return np.concatenate([np.repeat(d[..., None], 3, axis=2), lab], axis=1)


def run(out: Path, episodes: int = 3, seed: int = 0) -> dict[str, Any]:
    """Render ``episodes`` seeded episodes of each task into ``out``."""
    import imageio.v2 as imageio

    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    for tid in tasks.TASK_IDS:
        env = gym.make(tid, obs_mode="none")
        base: Any = env.unwrapped
        (out / tid).mkdir(exist_ok=True)
        records = []
        for k in range(episodes):
            s = seed + k
            env.reset(seed=s)
            cap = base.capture()
            pc = object_points(cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng(s))
            ratios = visible_ratios(cap.part_labels, base.amodal_pixel_counts())
            imageio.imwrite(out / tid / f"episode_{s}.png", _image(cap.depth, cap.part_labels))
            gt = base.ground_truth()
            records.append(
                {
                    "seed": s,
                    "instance": base.asset.instance_id,
                    "target_part": base.target_part,
                    "object_pixels": int(cap.mask.sum()),
                    "points": len(pc.points),
                    "visible_ratio": dict(zip(base.asset.part_names, np.round(ratios, 3).tolist(), strict=True)),
                    "joints": [{"child": j.child, "type": j.type, "state": round(j.state, 4)} for j in gt.joints],
                }
            )
        env.close()
        summary[tid] = records
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
