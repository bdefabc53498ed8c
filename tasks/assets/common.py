"""Small shared helpers for the procedural generators."""

from __future__ import annotations

import numpy as np

from harness.contract.geometry import make_pose
from tasks.assets.spec import FloatArray, Geom


def box(center: tuple[float, float, float], half: tuple[float, float, float], grasp: bool = False) -> Geom:
    """An axis-aligned box primitive centred at ``center`` with half-sizes ``half`` (m)."""
    return Geom("box", np.asarray(half, dtype=np.float64), make_pose(None, center), grasp)


def capsule_y(center: tuple[float, float, float], half_length: float, radius: float) -> Geom:
    """A graspable capsule lying along the y axis."""
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # x -> y
    return Geom("capsule", np.array([half_length, radius, radius]), make_pose(rz, center), True)


def uniform(rng: np.random.Generator, low: float, high: float) -> float:
    """One float drawn uniformly from [low, high)."""
    return float(rng.uniform(low, high))


def bounds_half_extents(geoms: tuple[Geom, ...]) -> tuple[FloatArray, FloatArray]:
    """Centre (3,) and half-extents (3,) of the axis-aligned bounds of box geoms."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for g in geoms:
        r = np.abs(g.pose[:3, :3]) @ (
            g.half_size
            if g.shape == "box"
            else np.array([g.half_size[0] + g.half_size[1], g.half_size[1], g.half_size[1]])
        )
        lo = np.minimum(lo, g.pose[:3, 3] - r)
        hi = np.maximum(hi, g.pose[:3, 3] + r)
    return (lo + hi) / 2, (hi - lo) / 2
