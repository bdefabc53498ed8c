"""Where a drawer's handle is, from the observed points on the estimated drawer.

The grasp-and-pull policy never reads an asset's handle annotation: it looks at the depth
camera's points near the front face of the *estimated* drawer box and finds the handle as the
points that stand proud of the drawer's front panel. Steps, in the estimated part's frame
(x out of the front face, y left, z up; half-sizes ``e``):

1. **Window**: points within ``e_y + margin`` and ``e_z + margin`` of the box's centre across
   the face and from ``depth_behind`` behind to ``depth_ahead`` ahead of its front face (the
   margins absorb the estimate's error). Where that window holds no handle, it is searched
   once more reaching ``depth_behind_retry`` behind: a closed drawer's depth is hidden, and a
   model that has not seen the object's shape may put its front face 10-15 cm ahead of the
   real one (a deep window from the start would let a recessed carcass frame pass for the panel).
2. **Panel**: the plane that most window points lie on (within ``plane_tol``; seeded RANSAC,
   then a least-squares refit) among planes facing within ``max_tilt_deg`` of the box's x is
   the front panel (the panel covers far more pixels than a handle, and it is found in the
   data, so a few degrees of rotation error in the estimate do not tilt it).
3. **Handle**: points from ``min_standoff`` to ``max_standoff`` in front of the panel, grouped
   into connected clusters on a ``cell`` grid across the face; among the clusters of at least
   ``min_points`` whose middle lies within the estimated face, the one nearest the face's
   centre is the handle. A bar standing upright (more than ``max_upright`` times as tall as it
   is wide) is a door's, not a drawer's: a drawer's handle runs across the drawer or is a knob.

The grasp point is the handle cluster's middle across the face (the mid-range of its y, the
median of its z) at its front (the 95th percentile of x of its points within ``grasp_band``
of that middle: over a long bar a few degrees of yaw in the estimate move the front by
centimetres), in the world frame. No handle (a flush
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
    depth_behind_retry: float = 0.25
    depth_ahead: float = 0.06
    plane_tol: float = 0.004
    max_tilt_deg: float = 30.0
    trials: int = 200
    min_standoff: float = 0.012
    max_standoff: float = 0.08
    cell: float = 0.01
    min_points: int = 8
    max_upright: float = 2.0
    grasp_band: float = 0.02
    max_across: float | None = None  # with a hinge: the widest a handle is across it (a bar runs along it)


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
    points_world: FloatArray,
    part_pose: FloatArray,
    extents: FloatArray,
    search: HandleSearch | None = None,
    hinge: tuple[FloatArray, FloatArray] | None = None,
) -> HandleSighting | None:
    """The handle on the front face of the part at ``part_pose`` (world frame, box half-sizes
    ``extents``) among ``points_world`` (M, 3); None when none is seen (module docstring).
    With a ``hinge`` (a point on it and its axis, world frame: a door's), the handle is the
    cluster farthest from the hinge, and no wider across it than ``search.max_across``: a
    door's handle is at its free edge, and what stands proud nearer the hinge (a window's
    frame) is not one."""
    s = search or HandleSearch()
    if len(points_world) == 0:
        return None
    inv = invert_pose(part_pose)
    q = transform_points(inv, points_world)
    e = np.asarray(extents, dtype=np.float64)
    line = None if hinge is None else (transform_points(inv, np.asarray(hinge[0])[None])[0], inv[:3, :3] @ hinge[1])
    for behind in (s.depth_behind, s.depth_behind_retry):
        seen = _sighting(q, e, s, behind, line)
        if seen is not None:
            local, n, panel, size = seen
            return HandleSighting(transform_points(part_pose, local[None])[0], n, panel, size)
    return None


def _sighting(
    q: FloatArray, e: FloatArray, s: HandleSearch, behind: float, hinge: tuple[FloatArray, FloatArray] | None = None
) -> tuple[FloatArray, int, float, FloatArray] | None:
    """(grasp point, handle points, panel x, handle size) in the part's frame, from the points
    ``q`` of that frame within a window reaching ``behind`` behind the face; None if none.
    ``hinge``: (point, axis) in the part's frame, for a door (:func:`find_handle`)."""
    window = q[
        (np.abs(q[:, 1]) <= e[1] + s.margin)
        & (np.abs(q[:, 2]) <= e[2] + s.margin)
        & (q[:, 0] >= e[0] - behind)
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
    # a bar standing upright is a door's handle (a drawer's runs across it, or is a knob)
    groups = [g for g in groups if np.ptp(proud[g, 2]) <= s.max_upright * max(np.ptp(proud[g, 1]), s.cell)]
    if hinge is not None:
        groups = _door_handles(proud, groups, hinge, s)
    if not groups:
        return None
    if hinge is not None:
        best = groups[0]
    else:
        best = min(groups, key=lambda g: float(np.linalg.norm(np.median(proud[g, 1:], axis=0))))
    h = proud[best]
    y_lo, y_hi = np.percentile(h[:, 1], [5, 95])
    z_lo, z_hi = np.percentile(h[:, 2], [5, 95])
    y_mid = (y_lo + y_hi) / 2
    # the handle's front where it is grasped: over a long bar a few degrees of yaw move the front
    near = h[np.abs(h[:, 1] - y_mid) <= s.grasp_band]
    near = near if len(near) >= 3 else h
    local = np.array([np.percentile(near[:, 0], 95), y_mid, np.median(near[:, 2])])
    return local, len(h), panel, np.array([y_hi - y_lo, z_hi - z_lo])


def _door_handles(
    proud: FloatArray, groups: list[np.ndarray], hinge: tuple[FloatArray, FloatArray], s: HandleSearch
) -> list[np.ndarray]:
    """The clusters no wider across the hinge than ``s.max_across``, farthest from it first."""
    point, axis = hinge
    axis = axis / np.linalg.norm(axis)
    across = np.cross(axis, [1.0, 0.0, 0.0])  # in the face, square to the hinge
    if np.linalg.norm(across) < 1e-6:
        return groups
    across /= np.linalg.norm(across)

    def off_hinge(g: np.ndarray) -> float:
        r = np.median(proud[g], axis=0) - point
        return float(np.linalg.norm(r - axis * (r @ axis)))

    narrow = [g for g in groups if s.max_across is None or np.ptp(proud[g] @ across) <= s.max_across]
    return sorted(narrow, key=off_hinge, reverse=True)
