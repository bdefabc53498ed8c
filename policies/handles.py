"""Where a drawer's handle is, from the observed points on the estimated drawer.

The grasp-and-pull policy never reads an asset's handle annotation: it looks at the depth
camera's points near the front face of the *estimated* drawer box and finds the handle as the
points that stand proud of the drawer's front panel. Steps, in the estimated part's frame
(x out of the front face, y left, z up; half-sizes ``e``):

1. **Window**: points within ``e_y + margin`` and ``e_z + margin`` of the box's centre across
   the face and from ``depth_behind`` behind to ``depth_ahead`` ahead of its front face (the
   margins absorb the estimate's error).
2. **Panel**: the plane that most window points lie on (within ``plane_tol``; seeded RANSAC,
   then a least-squares refit) among planes facing within ``max_tilt_deg`` of the box's x is
   the front panel (the panel covers far more pixels than a handle, and it is found in the
   data, so a few degrees of rotation error in the estimate do not tilt it).
3. **Handle**: points from ``min_standoff`` to ``max_standoff`` in front of the panel, grouped
   into connected clusters on a ``cell`` grid across the face; among the clusters of at least
   ``min_points`` whose middle lies within the estimated face, the one nearest the face's
   centre is the handle.

The grasp point is the handle cluster's middle across the face (the mid-range of its y, the
median of its z) at its front (the 95th percentile of x), in the world frame. No handle (a flush
front, a handle out of view, no points) is said as such, and the policy then grasps the box's
front face as before.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from harness.contract.geometry import FloatArray, invert_pose, transform_points


@dataclasses.dataclass(frozen=True)
class HandleSearch:
    """The handle finder's constants (metres, pixels)."""

    margin: float = 0.03
    depth_behind: float = 0.10
    depth_ahead: float = 0.06
    plane_tol: float = 0.004
    max_tilt_deg: float = 30.0
    trials: int = 200
    min_standoff: float = 0.012
    max_standoff: float = 0.08
    cell: float = 0.01
    min_points: int = 8


@dataclasses.dataclass(frozen=True)
class HandleSighting:
    """A handle seen on the estimated part.

    Attributes:
        grasp: (3,) the handle's front middle, world frame, metres.
        points: How many observed points make the handle.
        panel_x: Where the front panel's plane crosses the part's x axis, metres from its box
            centre.
        size: (2,) the handle cluster's extent across the face (y, z), metres.
    """

    grasp: FloatArray
    points: int
    panel_x: float
    size: FloatArray


def _clusters(yz: FloatArray, cell: float) -> list[np.ndarray]:
    """Index arrays of the 8-connected clusters of occupied ``cell`` grid squares of ``yz``."""
    keys = np.floor(yz / cell).astype(np.int64)
    keys -= keys.min(axis=0)
    grid = np.zeros(keys.max(axis=0) + 1, dtype=bool)
    grid[keys[:, 0], keys[:, 1]] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    of_point = labels[keys[:, 0], keys[:, 1]]
    return [np.flatnonzero(of_point == k) for k in range(1, n + 1)]


def _panel(points: FloatArray, s: HandleSearch) -> tuple[FloatArray, FloatArray] | None:
    """(unit normal facing +x, a point) of the plane most ``points`` lie on among those facing
    within ``s.max_tilt_deg`` of +x; None if none holds ``s.min_points``. Seeded: the same points
    give the same plane."""
    rng = np.random.default_rng(0)
    cos_max = np.cos(np.deg2rad(s.max_tilt_deg))
    best, best_count = None, s.min_points - 1
    for _ in range(s.trials):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-9 or abs(n[0]) / norm < cos_max:
            continue
        n = n / norm
        inliers = np.abs((points - a) @ n) <= s.plane_tol
        if int(inliers.sum()) > best_count:
            best, best_count = inliers, int(inliers.sum())
    if best is None:
        return None
    on = points[best]
    origin = on.mean(axis=0)
    n = np.linalg.svd(on - origin, full_matrices=False)[2][-1]  # least-squares normal of the inliers
    return (n if n[0] > 0 else -n), origin


def find_handle(
    points_world: FloatArray, part_pose: FloatArray, extents: FloatArray, search: HandleSearch | None = None
) -> HandleSighting | None:
    """The handle on the front face of the part at ``part_pose`` (world frame, box half-sizes
    ``extents``) among ``points_world`` (M, 3); None when none is seen (module docstring)."""
    s = search or HandleSearch()
    if len(points_world) == 0:
        return None
    q = transform_points(invert_pose(part_pose), points_world)
    e = np.asarray(extents, dtype=np.float64)
    window = q[
        (np.abs(q[:, 1]) <= e[1] + s.margin)
        & (np.abs(q[:, 2]) <= e[2] + s.margin)
        & (q[:, 0] >= e[0] - s.depth_behind)
        & (q[:, 0] <= e[0] + s.depth_ahead)
    ]
    if len(window) < s.min_points:
        return None
    fit = _panel(window, s)
    if fit is None:
        return None
    normal, origin = fit
    height = (window - origin) @ normal
    proud = window[(height >= s.min_standoff) & (height <= s.max_standoff)]
    panel = float(origin @ normal / normal[0])
    groups = [g for g in _clusters(proud[:, 1:], s.cell) if len(g) >= s.min_points] if len(proud) else []
    # a handle lies on its drawer's front: a cluster centred beyond the estimated face is another's
    groups = [g for g in groups if np.all(np.abs(np.median(proud[g, 1:], axis=0)) <= e[1:])]
    if not groups:
        return None
    best = min(groups, key=lambda g: float(np.linalg.norm(np.median(proud[g, 1:], axis=0))))
    h = proud[best]
    y_lo, y_hi = np.percentile(h[:, 1], [5, 95])
    z_lo, z_hi = np.percentile(h[:, 2], [5, 95])
    local = np.array([np.percentile(h[:, 0], 95), (y_lo + y_hi) / 2, np.median(h[:, 2])])
    grasp = transform_points(part_pose, local[None])[0]
    return HandleSighting(grasp, len(h), panel, np.array([y_hi - y_lo, z_hi - z_lo]))
