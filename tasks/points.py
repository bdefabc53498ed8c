"""From a rendered depth frame to the point cloud an estimator sees.

Back-projection uses the OpenCV pinhole model: a pixel (u, v) with depth z maps to
``((u - cx) z / fx, (v - cy) z / fy, z)`` in the camera frame (x right, y down, z forward).

The *visible ratio* of a part is the number of its pixels that are visible in the frame divided
by the number of pixels it covers when rendered alone from the same camera (nothing else in the
scene, neither the robot nor the object's other parts). 1 means unoccluded; parts outside the
image count as 0 / 0 and are reported as 0.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from harness.contract import ContractError
from harness.contract.geometry import backproject

DEFAULT_POINTS = 1024


@dataclasses.dataclass(frozen=True)
class PointCloud:
    """A masked object point cloud.

    Attributes:
        points: (N, 3) float32 camera-frame points, metres.
        labels: (N,) int16 part index of each point (training and diagnostics only).
    """

    points: NDArray[np.float32]
    labels: NDArray[np.int16]


def object_points(
    depth: np.ndarray,
    part_labels: np.ndarray,
    intrinsics: np.ndarray,
    rng: np.random.Generator,
    n_points: int = DEFAULT_POINTS,
) -> PointCloud:
    """The masked object as ``n_points`` camera-frame points with part labels.

    Points are drawn without replacement when there are enough, with replacement otherwise.

    Raises:
        ContractError: the depth is empty, not finite, or no object pixel has depth.
    """
    if depth.size == 0 or depth.ndim != 2:
        raise ContractError(f"depth image must be a non-empty (H, W) array, got shape {depth.shape}")
    if not np.all(np.isfinite(depth)):
        raise ContractError("depth image contains NaN or infinity")
    mask = (part_labels >= 0) & (depth > 0)
    pts = backproject(depth, intrinsics, mask)
    if len(pts) == 0:
        raise ContractError("no object pixel has a valid depth: the object is not in view")
    labels = part_labels[mask].astype(np.int16)
    idx = rng.choice(len(pts), size=n_points, replace=len(pts) < n_points)
    return PointCloud(pts[idx].astype(np.float32), labels[idx])


def visible_ratios(part_labels: np.ndarray, amodal_counts: np.ndarray) -> np.ndarray:
    """Visible ratio (P,) of every part; see the module docstring."""
    visible = np.bincount(part_labels[part_labels >= 0].ravel(), minlength=len(amodal_counts))[: len(amodal_counts)]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(amodal_counts > 0, visible / np.maximum(amodal_counts, 1), 0.0)
    return np.clip(ratio, 0.0, 1.0)
