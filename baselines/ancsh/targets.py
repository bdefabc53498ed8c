"""A-NCSH's training targets from apeloop's ``gen-data`` samples (numpy only).

A ``gen-data`` directory holds shards ``shard_*.npz`` of camera-frame samples: ``points``
(N, M, 3), per-point part ``labels`` (N, M), part ``poses`` (N, P, 4, 4) (amodal box centre,
canonical axes), ``extents`` (N, P, 3) half-sizes, joint ``axes`` and ``pivots`` (N, J, 3) and
``states`` (N, J) (0 = closed). A-NCSH (Li et al., CVPR 2020) learns, per point:

- **NPCS**, the point in its part's normalised coordinate space: ``R_p^T (x - t_p) / s_p`` with
  ``s_p`` the length of the part box's diagonal (``2 |e_p|``), so a part lies in about
  ``[-0.5, 0.5]^3``;
- **NAOCS**, the point in the object's articulation-aware space: every child moved back to its
  closed state, then in the root part's frame over the root's diagonal ``s_0``. The joints are
  fixed there: ``axis`` ``R_0^T u`` and ``pivot`` ``R_0^T (q - t_0) / s_0``;
- **joint votes** (child parts' points): a heat ``1 - d / HEAT_RADIUS`` (clipped at 0) of the
  NAOCS distance d to the joint axis, the unit vector to the axis and the axis direction.

Part canonical frames coincide with the root's when every joint is closed (apeloop's
convention), so the closed state of a child point is ``x - state u`` (prismatic) or ``x`` turned
by ``-state`` about the axis through the pivot (revolute).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HEAT_RADIUS = 0.5
"""NAOCS distance from a joint axis at which a point's heat reaches 0 (the root's diagonal is 1)."""


class ANCSHDataError(ValueError):
    """A ``gen-data`` directory cannot be read for A-NCSH."""


def load_samples(*directories: Path) -> dict[str, np.ndarray]:
    """Every finished shard of the directories, concatenated (the arrays of the module doc).

    Raises:
        ANCSHDataError: a directory holds no shard, or the shards' part counts differ.
    """
    keys = ("points", "labels", "poses", "extents", "axes", "pivots", "states")
    loaded = []
    for directory in directories:
        shards = [s for s in sorted(Path(directory).glob("shard_*.npz")) if not s.name.endswith(".tmp.npz")]
        if not shards:
            raise ANCSHDataError(f"{directory}: no shards; run apeloop gen-data first")
        for s in shards:
            with np.load(s, allow_pickle=False) as z:
                loaded.append({k: z[k] for k in keys})
    parts = {d["poses"].shape[1] for d in loaded}
    if len(parts) != 1:
        raise ANCSHDataError(f"shards with different part counts {sorted(parts)}; A-NCSH trains one layout")
    return {k: np.concatenate([d[k] for d in loaded]) for k in keys}


def rotate_about(points: np.ndarray, axis: np.ndarray, pivot: np.ndarray, angle: float) -> np.ndarray:
    """(M, 3) points turned by ``angle`` about the unit ``axis`` through ``pivot`` (Rodrigues)."""
    k = axis / np.linalg.norm(axis)
    v = points - pivot
    c, s = np.cos(angle), np.sin(angle)
    return pivot + v * c + np.cross(k, v) * s + np.outer(v @ k, k) * (1 - c)


def sample_targets(sample: dict[str, np.ndarray], revolute: bool) -> dict[str, np.ndarray]:
    """One sample's targets: ``npcs`` (M, 3), ``naocs`` (M, 3), ``heat`` (M, J), ``unitvec``
    (M, J, 3), ``axis_n`` and ``pivot_n`` (J, 3) (NAOCS) and ``ext_n`` (P, 3), each part's
    extents over its diagonal."""
    x = sample["points"].astype(np.float64)
    labels = sample["labels"].astype(np.int64)
    poses, ext = sample["poses"].astype(np.float64), sample["extents"].astype(np.float64)
    axes, pivots, states = sample["axes"].astype(np.float64), sample["pivots"], sample["states"]
    n_parts = poses.shape[0]
    diag = 2.0 * np.linalg.norm(ext, axis=1)  # (P,)
    npcs = np.zeros_like(x)
    rest = x.copy()
    for p in range(n_parts):
        on = labels == p
        r, t = poses[p, :3, :3], poses[p, :3, 3]
        npcs[on] = (x[on] - t) @ r / diag[p]
        if p > 0:
            u = axes[p - 1] / np.linalg.norm(axes[p - 1])
            if revolute:
                rest[on] = rotate_about(x[on], u, pivots[p - 1].astype(np.float64), -float(states[p - 1]))
            else:
                rest[on] = x[on] - float(states[p - 1]) * u
    r0, t0, s0 = poses[0, :3, :3], poses[0, :3, 3], diag[0]
    naocs = (rest - t0) @ r0 / s0
    axis_n = axes @ r0  # (J, 3): R_0^T u per row
    axis_n /= np.linalg.norm(axis_n, axis=1, keepdims=True)
    pivot_n = (pivots.astype(np.float64) - t0) @ r0 / s0
    n_joints = n_parts - 1
    heat = np.zeros((len(x), n_joints))
    unitvec = np.zeros((len(x), n_joints, 3))
    for j in range(n_joints):
        on = labels == j + 1
        v = naocs[on] - pivot_n[j]
        foot = pivot_n[j] + np.outer(v @ axis_n[j], axis_n[j])  # nearest points of the axis
        to_axis = foot - naocs[on]
        d = np.linalg.norm(to_axis, axis=1)
        heat[on, j] = np.clip(1.0 - d / HEAT_RADIUS, 0.0, 1.0)
        unitvec[on, j] = to_axis / np.maximum(d, 1e-9)[:, None]
    return {
        "npcs": npcs,
        "naocs": naocs,
        "heat": heat,
        "unitvec": unitvec,
        "axis_n": axis_n,
        "pivot_n": pivot_n,
        "ext_n": ext / diag[:, None],
    }


def dataset_targets(data: dict[str, np.ndarray], revolute: bool) -> dict[str, np.ndarray]:
    """:func:`sample_targets` of every sample, stacked (float32), beside ``points`` (centred on
    each cloud's centroid, as the network sees them) and ``labels``."""
    per = [sample_targets({k: v[i] for k, v in data.items()}, revolute) for i in range(len(data["points"]))]
    out = {k: np.stack([t[k] for t in per]).astype(np.float32) for k in per[0]}
    pts = data["points"].astype(np.float32)
    out["points"] = pts - pts.mean(axis=1, keepdims=True)
    out["labels"] = data["labels"].astype(np.int64)
    return out
