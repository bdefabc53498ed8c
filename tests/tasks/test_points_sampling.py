"""Depth to points: the pinhole model by hand, sampling without replacement when there are
enough points and with replacement otherwise, labels that follow their points, visible ratios."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract import ContractError
from tasks.points import DEFAULT_POINTS, backproject, object_points, visible_ratios

pytestmark = pytest.mark.unit

K = np.array([[100.0, 0.0, 20.0], [0.0, 110.0, 15.0], [0.0, 0.0, 1.0]])


def test_backproject_a_pixel_by_hand() -> None:
    depth = np.zeros((30, 40), np.float32)
    depth[12, 31] = 2.0  # row v = 12, column u = 31
    mask = np.ones((30, 40), bool)
    pts = backproject(depth, K, mask)
    # x = (u - cx) z / fx = (31 - 20) * 2 / 100, y = (v - cy) z / fy = (12 - 15) * 2 / 110
    np.testing.assert_allclose(pts, [[0.22, -6.0 / 110.0, 2.0]], rtol=1e-12)
    assert pts.dtype == np.float64


def test_backproject_keeps_masked_pixels_with_depth_in_row_major_order() -> None:
    depth = np.array([[1.0, 0.0, 2.0], [4.0, 5.0, 0.5]], np.float32)
    mask = np.array([[True, True, True], [False, True, True]])
    k = np.array([[2.0, 0.0, 1.0], [0.0, 4.0, 0.5], [0.0, 0.0, 1.0]])
    pts = backproject(depth, k, mask)
    # pixel (v, u): (0, 0) z 1, (0, 1) has no depth, (0, 2) z 2, (1, 0) is unmasked, (1, 1) z 5, (1, 2) z 0.5
    expected = [
        [(0 - 1) * 1 / 2, (0 - 0.5) * 1 / 4, 1.0],
        [(2 - 1) * 2 / 2, (0 - 0.5) * 2 / 4, 2.0],
        [(1 - 1) * 5 / 2, (1 - 0.5) * 5 / 4, 5.0],
        [(2 - 1) * 0.5 / 2, (1 - 0.5) * 0.5 / 4, 0.5],
    ]
    np.testing.assert_allclose(pts, expected, rtol=1e-12)
    assert backproject(depth, k, np.zeros_like(mask)).shape == (0, 3)


def _scene(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """A depth image whose every pixel has its own depth (so each point is unique) and labels
    0, 1, 2 by row, -1 (background) on the last row."""
    depth = (1.0 + np.arange(h * w, dtype=np.float32).reshape(h, w) / 100).astype(np.float32)
    labels = np.repeat(np.arange(h, dtype=np.int16) % 3, w).reshape(h, w)
    labels[-1] = -1
    return depth, labels


def _pixel_points(depth: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mask = (labels >= 0) & (depth > 0)
    return backproject(depth, K, mask).astype(np.float32), labels[mask]


def test_enough_points_are_drawn_without_replacement() -> None:
    depth, labels = _scene(9, 8)  # 8 object rows of 8 pixels: 64 object points
    pts, lab = _pixel_points(depth, labels)
    assert len(pts) == 64
    for n in (10, 63, 64):  # 64: exactly as many as there are
        pc = object_points(depth, labels, K, np.random.default_rng(n), n_points=n)
        assert pc.points.shape == (n, 3) and pc.points.dtype == np.float32 and pc.labels.dtype == np.int16
        assert len(np.unique(pc.points, axis=0)) == n  # all distinct
        for p, label in zip(pc.points, pc.labels, strict=True):
            (i,) = np.nonzero((pts == p).all(axis=1))[0]
            assert lab[i] == label  # each label belongs to its point
    every = object_points(depth, labels, K, np.random.default_rng(0), n_points=64)
    assert {tuple(p) for p in every.points} == {tuple(p) for p in pts}  # a permutation of all points


def test_too_few_points_are_drawn_with_replacement() -> None:
    depth, labels = _scene(4, 5)  # 3 object rows: 15 points
    pts, lab = _pixel_points(depth, labels)
    pc = object_points(depth, labels, K, np.random.default_rng(0), n_points=100)
    assert pc.points.shape == (100, 3) and pc.labels.shape == (100,)
    rows = {tuple(p) for p in pts}
    assert {tuple(p) for p in pc.points} <= rows
    assert len({tuple(p) for p in pc.points}) == 15  # 100 draws from 15 cover them all (p > 0.99)
    for p, label in zip(pc.points, pc.labels, strict=True):
        (i,) = np.nonzero((pts == p).all(axis=1))[0]
        assert lab[i] == label
    one_more = object_points(depth, labels, K, np.random.default_rng(0), n_points=16)  # needs a repeat
    assert one_more.points.shape == (16, 3) and {tuple(p) for p in one_more.points} <= rows


def test_default_point_count_and_determinism() -> None:
    depth, labels = _scene(9, 8)
    pc = object_points(depth, labels, K, np.random.default_rng(3))
    assert pc.points.shape == (DEFAULT_POINTS, 3) and DEFAULT_POINTS == 1024
    again = object_points(depth, labels, K, np.random.default_rng(3))
    np.testing.assert_array_equal(pc.points, again.points)
    np.testing.assert_array_equal(pc.labels, again.labels)


def test_background_and_pixels_without_depth_are_not_object_points() -> None:
    depth = np.array([[1.0, 0.0], [2.0, 3.0]], np.float32)
    labels = np.array([[0, 1], [-1, 2]], np.int16)  # label 0 is a part; -1 the background
    pc = object_points(depth, labels, K, np.random.default_rng(0), n_points=2)
    assert sorted(pc.labels.tolist()) == [0, 2]
    assert sorted(pc.points[:, 2].tolist()) == [1.0, 3.0]


def test_bad_depth_images_are_rejected() -> None:
    labels = np.zeros((4, 4), np.int16)
    rng = np.random.default_rng(0)
    with pytest.raises(ContractError, match=r"^no object pixel has a valid depth: the object is not in view$"):
        object_points(np.zeros((4, 4), np.float32), labels, K, rng)
    with pytest.raises(ContractError, match="not in view"):
        object_points(np.ones((4, 4), np.float32), np.full((4, 4), -1, np.int16), K, rng)
    depth = np.ones((4, 4), np.float32)
    depth[1, 2] = np.inf
    with pytest.raises(ContractError, match=r"^depth image contains NaN or infinity$"):
        object_points(depth, labels, K, rng)
    with pytest.raises(ContractError, match="non-empty"):
        object_points(np.zeros((0, 4), np.float32), np.zeros((0, 4), np.int16), K, rng)
    with pytest.raises(ContractError, match="non-empty"):
        object_points(np.ones(4, np.float32), np.zeros(4, np.int16), K, rng)


def test_visible_ratios() -> None:
    labels = np.full((10, 10), -1, np.int16)
    labels[:2, :] = 0  # 20 pixels of part 0
    labels[2:3, :5] = 1  # 5 of part 1
    labels[9, 9] = 3  # a label beyond the parts counted is ignored
    assert visible_ratios(labels, np.array([40, 5, 0])).tolist() == [0.5, 1.0, 0.0]
    # more visible than rendered alone (round-off of the two renders) is clipped to 1
    assert visible_ratios(labels, np.array([10, 4])).tolist() == [1.0, 1.0]
    # a part covering one pixel alone, visible: 1 / 1; a part with no rendered pixel reports 0
    one = np.array([[0, 1], [-1, -1]], np.int16)
    assert visible_ratios(one, np.array([1, 0])).tolist() == [1.0, 0.0]
    assert visible_ratios(one, np.array([2, 1])).tolist() == [0.5, 1.0]
    # a part outside the image: 0 / 0 is reported as 0
    assert visible_ratios(np.full((3, 3), -1, np.int16), np.array([0, 7])).tolist() == [0.0, 0.0]
