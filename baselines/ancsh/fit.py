"""A-NCSH's pose fitting: Umeyama similarity fits inside RANSAC, per part (NPCS) and for the
whole object (NAOCS), and the joint-constrained refinement of the part poses.

A similarity ``(s, R, t)`` maps normalised coordinates y to camera points ``x = s R y + t``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation


@dataclasses.dataclass(frozen=True)
class Similarity:
    """``x = scale * rotation @ y + translation``; ``inliers`` (M,) bool of the points it was fit on."""

    scale: float
    rotation: np.ndarray
    translation: np.ndarray
    inliers: np.ndarray

    def apply(self, y: np.ndarray) -> np.ndarray:
        return self.scale * y @ self.rotation.T + self.translation


def umeyama(y: np.ndarray, x: np.ndarray, weights: np.ndarray | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """Least-squares ``(s, R, t)`` with ``x ~ s R y + t`` for (M, 3) correspondences (Umeyama 1991),
    optionally weighted."""
    w = np.ones(len(y)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    my, mx = w @ y, w @ x
    yc, xc = y - my, x - mx
    cov = (xc * w[:, None]).T @ yc
    u, d, vt = np.linalg.svd(cov)
    sign = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[-1] = -1.0
    r = (u * sign) @ vt
    var = float(w @ (yc**2).sum(axis=1))
    s = float((d * sign).sum() / max(var, 1e-12))
    return s, r, mx - s * r @ my


def ransac_similarity(
    y: np.ndarray, x: np.ndarray, rng: np.random.Generator, threshold: float = 0.01, iterations: int = 200
) -> Similarity | None:
    """The similarity most (M, 3) correspondences agree with to ``threshold`` metres, refit on
    its inliers; None with fewer than 4 points."""
    if len(y) < 4:
        return None
    best = np.zeros(len(y), dtype=bool)
    for _ in range(iterations):
        pick = rng.choice(len(y), 4, replace=False)
        s, r, t = umeyama(y[pick], x[pick])
        if not np.isfinite(s) or s <= 0:
            continue
        inliers = np.linalg.norm(s * y @ r.T + t - x, axis=1) < threshold
        if inliers.sum() > best.sum():
            best = inliers
    if best.sum() < 4:
        best = np.ones(len(y), dtype=bool)
    s, r, t = umeyama(y[best], x[best])
    return Similarity(s, r, t, best)


REFINE_POINTS = 128
"""Inliers per part the joint-constrained refinement reads at most (evenly strided)."""


def refine_with_joints(
    parts: list[Similarity],
    ys: list[np.ndarray],
    xs: list[np.ndarray],
    kind: str,
    axes_root: np.ndarray,
    states: np.ndarray,
) -> tuple[list[Similarity], np.ndarray]:
    """The part similarities (the root first, then its children) refined under their joints:
    every child's rotation is the root's (prismatic) or the root's turned by the child's angle
    about its joint axis (``axes_root`` (J, 3), unit, in the root's frame; revolute), all fitted
    together by least squares over every part's inlier correspondences (``ys``, ``xs``; at most
    :data:`REFINE_POINTS` of each). The
    revolute angles start at ``states`` (J,); returns the refined similarities and the angles
    (``states`` unchanged for prismatic joints)."""
    n = len(parts)
    revolute = kind == "revolute"
    keep = [np.flatnonzero(p.inliers)[:: max(1, int(p.inliers.sum()) // REFINE_POINTS)] for p in parts]
    y_in = [y[k] for y, k in zip(ys, keep, strict=True)]
    x_in = [x[k] for x, k in zip(xs, keep, strict=True)]
    head = 3 + (n - 1 if revolute else 0)
    start: list[np.ndarray | list[float]] = [
        Rotation.from_matrix(parts[0].rotation).as_rotvec(),
        np.asarray(states, float) if revolute else [],
    ]
    start += [np.r_[p.translation, np.log(max(p.scale, 1e-6))] for p in parts]
    x0 = np.concatenate([np.asarray(v, dtype=np.float64) for v in start])

    def unpack(v: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        r_root = Rotation.from_rotvec(v[:3]).as_matrix()
        turns = [Rotation.from_rotvec(axes_root[j] * v[3 + j]).as_matrix() for j in range(n - 1)] if revolute else []
        rots = [r_root] + ([r_root @ t for t in turns] if revolute else [r_root] * (n - 1))
        body = v[head:].reshape(n, 4)
        return rots, body[:, :3], np.exp(body[:, 3])

    def residuals(v: np.ndarray) -> np.ndarray:
        rots, ts, ss = unpack(v)
        return np.concatenate(
            [(s * y @ r.T + t - x).ravel() for r, t, s, y, x in zip(rots, ts, ss, y_in, x_in, strict=True)]
        )

    sol = least_squares(residuals, x0, method="trf")
    rots, ts, ss = unpack(sol.x)
    refined = [Similarity(float(s), r, t, p.inliers) for r, t, s, p in zip(rots, ts, ss, parts, strict=True)]
    return refined, (sol.x[3:head].copy() if revolute else np.asarray(states, float))
