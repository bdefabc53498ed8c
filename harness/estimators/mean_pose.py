"""The ``mean-pose`` estimator: what knowing the category alone is worth, a floor for every table.

It ignores the observation but for the centroid of its points: every part gets the category's
mean camera-frame rotation and mean extents, placed at the centroid plus the mean offset of
that part from the centroid; every joint the mean axis, pivot offset and state. The means come
from a category's training split (``apeloop fit-mean-pose``, which reads the samples that
``apeloop gen-data`` writes); each category's kit ships its own as JSON
(:meth:`~harness.contract.CategorySpec.mean_pose_path`), and ``mean-pose:stats=FILE`` takes any.

Rotations are averaged by the chordal L2 mean (the projection of their sum onto SO(3)), axes as
unit vectors (their normalised sum), everything else arithmetically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from harness.contract import (
    CATEGORIES,
    ArticulationEstimate,
    Estimator,
    EstimatorError,
    Joint,
    Observation,
    Part,
    RegistryError,
)
from harness.contract.geometry import chordal_mean, make_pose


def fit(
    category: str,
    points: np.ndarray,
    poses: np.ndarray,
    extents: np.ndarray,
    axes: np.ndarray,
    pivots: np.ndarray,
    states: np.ndarray,
) -> dict[str, Any]:
    """The statistics of N training samples of P parts and J = P - 1 joints (camera frame).

    Args:
        category: The category they belong to.
        points: (N, M, 3) observed clouds (their centroids anchor the offsets).
        poses: (N, P, 4, 4) part poses.
        extents: (N, P, 3) half-sizes.
        axes: (N, J, 3) joint axes; pivots: (N, J, 3); states: (N, J).

    Returns:
        JSON-ready statistics: ``category``, ``samples``, per part ``rotation`` (3x3),
        ``offset`` and ``extents``, per joint ``axis``, ``pivot_offset`` and ``state``.
    """
    centroid = np.asarray(points, dtype=np.float64).mean(axis=1)  # (N, 3)
    poses = np.asarray(poses, dtype=np.float64)
    parts = [
        {
            "rotation": chordal_mean(poses[:, p, :3, :3]).tolist(),
            "offset": (poses[:, p, :3, 3] - centroid).mean(axis=0).tolist(),
            "extents": np.asarray(extents, dtype=np.float64)[:, p].mean(axis=0).tolist(),
        }
        for p in range(poses.shape[1])
    ]
    joints = []
    for j in range(np.asarray(axes).shape[1]):
        a = np.asarray(axes, dtype=np.float64)[:, j]
        a = a / np.linalg.norm(a, axis=1, keepdims=True)
        mean_axis = a.sum(axis=0)
        joints.append(
            {
                "axis": (mean_axis / np.linalg.norm(mean_axis)).tolist(),
                "pivot_offset": (np.asarray(pivots, dtype=np.float64)[:, j] - centroid).mean(axis=0).tolist(),
                "state": float(np.asarray(states, dtype=np.float64)[:, j].mean()),
            }
        )
    return {"category": category, "samples": len(centroid), "parts": parts, "joints": joints}


class MeanPoseEstimator(Estimator):
    """The category's mean pose at the observed centroid (see the module docstring).

    Args:
        stats: A statistics file of :func:`fit` (JSON); default the one the category's kit
            ships.

    Raises:
        EstimatorError: (in :meth:`prepare` or :meth:`estimate`) an unknown category, a missing
            or malformed statistics file, or one of another category or part count.
    """

    def __init__(self, stats: str | None = None) -> None:
        self.stats = stats
        self._loaded: dict[str, dict[str, Any]] = {}

    def prepare(self, category: str) -> None:
        self._stats(category)

    def _stats(self, category: str) -> dict[str, Any]:
        if category in self._loaded:
            return self._loaded[category]
        try:
            spec = CATEGORIES.get(category)
        except RegistryError as exc:
            raise EstimatorError(f"mean-pose: {exc}") from exc
        path = Path(self.stats) if self.stats else spec.mean_pose_path()
        if path is None:
            raise EstimatorError(
                f"mean-pose: the {category!r} kit ships no statistics; write them with "
                f"`apeloop fit-mean-pose --category {category} --out FILE` and pass mean-pose:stats=FILE"
            )
        try:
            stats = json.loads(path.read_text())
            ok = (
                stats["category"] == category
                and len(stats["parts"]) - 1 in spec.child_counts
                and len(stats["joints"]) == len(stats["parts"]) - 1
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise EstimatorError(f"mean-pose: cannot read statistics {path}: {exc}") from exc
        if not ok:
            raise EstimatorError(
                f"mean-pose: {path} holds statistics of a {stats.get('category')!r} with "
                f"{len(stats.get('parts', []))} parts, not a layout of a {category!r} "
                f"(1 + {spec.counts} parts); "
                f"write them with `apeloop fit-mean-pose --category {category}`"
            )
        self._loaded[category] = stats
        return stats

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        stats = self._stats(obs.category)
        spec = CATEGORIES.get(obs.category)
        if len(obs.points) == 0:
            raise EstimatorError("mean-pose: empty point cloud")
        centroid = np.asarray(obs.points, dtype=np.float64).mean(axis=0)
        names = spec.layout(len(stats["joints"]))  # checked on loading: one joint per child
        parts = tuple(
            Part(name, make_pose(np.array(p["rotation"]), centroid + np.array(p["offset"])), np.array(p["extents"]))
            for name, p in zip(names, stats["parts"], strict=True)
        )
        joints = tuple(
            Joint(
                spec.root,
                child,
                spec.joint_type,
                np.array(j["axis"]),
                centroid + np.array(j["pivot_offset"]),
                float(j["state"]),
                np.array(spec.joint_limits),
            )
            for child, j in zip(names[1:], stats["joints"], strict=True)
        )
        return ArticulationEstimate(obs.category, parts, joints)
