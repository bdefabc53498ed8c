"""A synthetic DICArt dataset: boxes posed by hand, no simulator.

Each sample is a parent box in front of the camera (z about 1 m, a random small tilt and any
yaw) with its children placed by the category's joint: drawers slide out along the parent's +x,
a lid turns about the parent's -y through a hinge on its back edge. Points are drawn uniformly
on the boxes' faces. The arrays follow :func:`dicart.data.load_dataset`, so the trainer reads
them like rendered data; the kinematics are exact, so the head targets invert them exactly.

numpy and scipy only (no dicart import), so the code before a change can read the same data.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

LAYOUTS = {"drawer": (4, "prismatic"), "laptop": (2, "revolute")}


def _pose(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, trans
    return t


def _box_points(pose: np.ndarray, ext: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points (n, 3) uniform on the faces of a box of half-sizes ``ext`` at ``pose``."""
    areas = np.array([ext[1] * ext[2], ext[0] * ext[2], ext[0] * ext[1]]).repeat(2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    local = rng.uniform(-1.0, 1.0, size=(n, 3)) * ext
    axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
    local[np.arange(n), axis] = sign * ext[axis]
    return local @ pose[:3, :3].T + pose[:3, 3]


def sample(
    category: str, rng: np.random.Generator, n_points: int, children: int | None = None
) -> dict[str, np.ndarray]:
    """One sample's arrays (points (M, 3), labels (M,), poses (P, 4, 4), extents (P, 3), axes,
    pivots (J, 3), states (J,)), camera frame, and the camera's extrinsics (4, 4); a drawer has
    ``children`` drawers (default 3), stacked from the top."""
    n_parts, kind = LAYOUTS[category]
    n_parts = n_parts if children is None else children + 1
    camera = Rotation.from_euler("x", -np.pi / 2 - rng.uniform(0.4, 1.0))  # looking down at the object
    r_p = (camera * Rotation.from_euler("zxy", [rng.uniform(-np.pi, np.pi), *rng.normal(0, 0.05, 2)])).as_matrix()
    t_p = np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.05, 3)
    parent = _pose(r_p, t_p)
    if kind == "prismatic":
        ext = [np.array([0.2, 0.25, 0.3]) * rng.uniform(0.8, 1.2, 3)]
        u_p, q_p = np.array([1.0, 0.0, 0.0]), np.zeros(3)
        rests = [np.array([0.01, 0.0, ext[0][2] * (2 / 3 - 2 * j / 3)]) for j in range(n_parts - 1)]
        ext += [np.array([ext[0][0], ext[0][1] * 0.9, ext[0][2] / 3.2]) for _ in range(n_parts - 1)]
        states = rng.uniform(0.0, 0.25, n_parts - 1)
    else:
        ext = [np.array([0.15, 0.2, 0.01]) * rng.uniform(0.8, 1.2, 3)]
        u_p, q_p = np.array([0.0, -1.0, 0.0]), np.array([-ext[0][0], 0.0, ext[0][2]])
        rests = [np.array([0.0, 0.0, 2 * ext[0][2]])]
        ext += [np.array([ext[0][0], ext[0][1], ext[0][2] / 2])]
        states = rng.uniform(0.3, 2.0, 1)
    poses = [parent]
    for j in range(n_parts - 1):
        if kind == "prismatic":
            motion = _pose(np.eye(3), states[j] * u_p)
        else:
            rot = Rotation.from_rotvec(u_p * states[j]).as_matrix()
            motion = _pose(rot, q_p - rot @ q_p)
        poses.append(parent @ motion @ _pose(np.eye(3), rests[j]))
    per_part = n_points // n_parts + 1
    pts = np.concatenate([_box_points(p, e, per_part, rng) for p, e in zip(poses, ext, strict=True)])
    labels = np.repeat(np.arange(n_parts), per_part).astype(np.int16)
    idx = rng.choice(len(pts), size=n_points, replace=False)
    return {
        "points": pts[idx].astype(np.float32),
        "labels": labels[idx],
        "poses": np.stack(poses).astype(np.float32),
        "extents": np.stack(ext).astype(np.float32),
        "axes": np.stack([r_p @ u_p] * (n_parts - 1)).astype(np.float32),
        "pivots": np.stack([r_p @ q_p + t_p] * (n_parts - 1)).astype(np.float32),
        "states": states.astype(np.float32),
        "extrinsics": _pose(camera.as_matrix(), np.zeros(3)),  # world-to-camera: the object is camera * its world pose
    }


def write_dataset(
    directory: Path,
    category: str,
    samples: int,
    n_points: int = 64,
    seed: int = 0,
    children: tuple[int, ...] = (),
) -> Path:
    """Write ``samples`` synthetic samples as one shard with its ``dataset.json``; returns
    ``directory``. With ``children``, sample i has ``children[i % len(children)]`` children, and
    the arrays are padded to the largest layout with a ``present`` mask, as gen-data writes them."""
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, samples, n_points])
    counts = [children[i % len(children)] if children else None for i in range(samples)]
    rows = [sample(category, rng, n_points, c) for c in counts]
    if children:
        n_max = max(children) + 1
        for r in rows:
            p = len(r["poses"])
            r["present"] = np.arange(n_max) < p
            r["poses"] = np.concatenate([r["poses"], np.repeat(r["poses"][:1], n_max - p, axis=0)])
            for key in ("extents", "axes", "pivots", "states"):
                v = r[key]
                r[key] = np.concatenate([v, np.zeros((n_max - p, *v.shape[1:]), v.dtype)])
    arrays = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
    arrays["seeds"] = np.arange(samples)
    arrays["noisy"] = np.zeros(samples, dtype=bool)
    np.savez_compressed(directory / "shard_00000.npz", **arrays)  # type: ignore[arg-type]
    meta = {"category": category, "split": "synthetic", "samples": samples, "n_points": n_points, "seed": seed}
    (directory / "dataset.json").write_text(json.dumps(meta))
    return directory
