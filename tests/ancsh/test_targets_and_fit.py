"""A-NCSH's targets and fits (baselines.ancsh) against exact synthetic geometry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from baselines.ancsh.fit import ransac_similarity, refine_with_joints, umeyama
from baselines.ancsh.targets import HEAT_RADIUS, rotate_about, sample_targets
from tests.dicart.synthetic import sample

pytestmark = pytest.mark.unit


def _similarity(rng: np.random.Generator) -> tuple[float, np.ndarray, np.ndarray]:
    return (
        float(rng.uniform(0.2, 2.0)),
        Rotation.random(random_state=rng.integers(1 << 31)).as_matrix(),
        rng.normal(0, 1, 3),
    )


def test_umeyama_recovers_a_similarity_exactly() -> None:
    rng = np.random.default_rng(0)
    s, r, t = _similarity(rng)
    y = rng.normal(0, 0.3, (50, 3))
    s2, r2, t2 = umeyama(y, s * y @ r.T + t)
    assert s2 == pytest.approx(s, rel=1e-9)
    np.testing.assert_allclose(r2, r, atol=1e-9)
    np.testing.assert_allclose(t2, t, atol=1e-9)
    assert np.linalg.det(umeyama(y, -y)[1]) == pytest.approx(1.0)  # never a reflection


def test_ransac_ignores_outliers_and_names_its_inliers() -> None:
    rng = np.random.default_rng(1)
    s, r, t = _similarity(rng)
    y = rng.normal(0, 0.3, (200, 3))
    x = s * y @ r.T + t + rng.normal(0, 0.001, (200, 3))
    bad = rng.random(200) < 0.3
    x[bad] += rng.normal(0, 0.5, (int(bad.sum()), 3))
    fit = ransac_similarity(y, x, rng, threshold=0.01, iterations=200)
    assert fit is not None and fit.scale == pytest.approx(s, rel=0.01)
    assert np.degrees(Rotation.from_matrix(fit.rotation.T @ r).magnitude()) < 0.5
    assert not fit.inliers[bad].any() and fit.inliers[~bad].mean() > 0.95
    assert ransac_similarity(y[:3], x[:3], rng) is None


@pytest.mark.parametrize("category", ["laptop", "drawer"])
def test_targets_invert_the_sample_geometry(category: str) -> None:
    s = sample(category, np.random.default_rng(2), 256)
    revolute = category == "laptop"
    t = sample_targets(s, revolute)
    poses, ext = s["poses"], s["extents"]
    diag = 2 * np.linalg.norm(ext, axis=1)
    for p in range(len(poses)):
        on = s["labels"] == p
        back = diag[p] * t["npcs"][on] @ poses[p, :3, :3].T + poses[p, :3, 3]
        np.testing.assert_allclose(back, s["points"][on], atol=1e-5)
        assert np.abs(t["npcs"][on]).max() <= 0.5 + 1e-6  # inside the part's box
    np.testing.assert_allclose(t["ext_n"], ext / diag[:, None], rtol=1e-6)
    # the child in its closed state: its canonical frame is the root's, at the closed offset
    r0 = poses[0, :3, :3]
    for j in range(len(poses) - 1):
        on = s["labels"] == j + 1
        closed_frame = t["naocs"][on] * diag[0]  # root frame, metres
        if revolute:
            moved = rotate_about(s["points"][on], s["axes"][j], s["pivots"][j], -float(s["states"][j]))
        else:
            moved = s["points"][on] - s["states"][j] * s["axes"][j]
        np.testing.assert_allclose(closed_frame, (moved - poses[0, :3, 3]) @ r0, atol=1e-5)
        np.testing.assert_allclose(t["axis_n"][j], s["axes"][j] @ r0, atol=1e-6)
        # heat and unit vectors point at the axis in NAOCS
        v = t["naocs"][on] + t["unitvec"][on, j] * ((1 - t["heat"][on, j]) * HEAT_RADIUS)[:, None]
        near = t["heat"][on, j] > 0
        off = np.cross(v[near] - t["pivot_n"][j], t["axis_n"][j])
        assert np.abs(off).max() < 1e-5


def test_rotate_about_matches_scipy() -> None:
    rng = np.random.default_rng(3)
    axis, pivot, pts = rng.normal(size=3), rng.normal(size=3), rng.normal(size=(20, 3))
    axis /= np.linalg.norm(axis)
    want = (pts - pivot) @ Rotation.from_rotvec(axis * 0.7).as_matrix().T + pivot
    np.testing.assert_allclose(rotate_about(pts, axis, pivot, 0.7), want, atol=1e-12)


@pytest.mark.parametrize("kind", ["revolute", "prismatic"])
def test_refinement_holds_the_joint_and_finds_the_angle(kind: str) -> None:
    rng = np.random.default_rng(4)
    r_root = Rotation.random(random_state=5).as_matrix()
    axis_root = np.array([0.0, -1.0, 0.0])
    angle = 0.6 if kind == "revolute" else 0.0
    r_child = r_root @ Rotation.from_rotvec(axis_root * angle).as_matrix()
    ys = [rng.normal(0, 0.3, (80, 3)) for _ in range(2)]
    truth = [(0.5, r_root, np.array([0.0, 0.1, 1.0])), (0.3, r_child, np.array([0.1, 0.0, 1.1]))]
    xs = [s * y @ r.T + t + rng.normal(0, 0.002, (80, 3)) for (s, r, t), y in zip(truth, ys, strict=True)]
    fits = [ransac_similarity(y, x, rng, threshold=0.02) for y, x in zip(ys, xs, strict=True)]
    assert fits[0] is not None and fits[1] is not None
    refined, states = refine_with_joints([fits[0], fits[1]], ys, xs, kind, axis_root[None], np.array([0.3]))
    rel = refined[0].rotation.T @ refined[1].rotation
    if kind == "revolute":
        assert states[0] == pytest.approx(0.6, abs=0.01)
        np.testing.assert_allclose(rel, Rotation.from_rotvec(axis_root * states[0]).as_matrix(), atol=1e-9)
    else:
        np.testing.assert_allclose(rel, np.eye(3), atol=1e-9)  # the child keeps the root's rotation
        assert states[0] == 0.3
    for f, (s, r, t) in zip(refined, truth, strict=True):
        assert np.degrees(Rotation.from_matrix(f.rotation.T @ r).magnitude()) < 1.0
        assert f.scale == pytest.approx(s, rel=0.02) and np.linalg.norm(f.translation - t) < 0.005
