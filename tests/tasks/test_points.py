"""Back-projection, resampling and visible ratios (tasks.points)."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract import ContractError
from tasks.points import backproject, object_points, visible_ratios

pytestmark = pytest.mark.unit

K = np.array([[100.0, 0.0, 20.0], [0.0, 110.0, 15.0], [0.0, 0.0, 1.0]])


def test_backprojection_reprojects_to_its_pixels() -> None:
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 2.0, size=(30, 40)).astype(np.float32)
    mask = rng.random((30, 40)) < 0.3
    pts = backproject(depth, K, mask)
    uvw = pts @ K.T
    v, u = np.nonzero(mask)
    np.testing.assert_allclose(uvw[:, 0] / uvw[:, 2], u, atol=1e-6)
    np.testing.assert_allclose(uvw[:, 1] / uvw[:, 2], v, atol=1e-6)


def test_resampling_and_labels() -> None:
    depth = np.ones((10, 10), np.float32)
    labels = np.full((10, 10), -1, np.int16)
    labels[:2, :] = 0
    labels[2:3, :5] = 1
    pc = object_points(depth, labels, K, np.random.default_rng(0), n_points=64)
    assert pc.points.shape == (64, 3) and set(np.unique(pc.labels)) == {0, 1}
    assert visible_ratios(labels, np.array([40, 5, 0])).tolist() == [0.5, 1.0, 0.0]


def test_bad_depth_images_are_rejected() -> None:
    labels = np.zeros((4, 4), np.int16)
    with pytest.raises(ContractError, match="not in view"):
        object_points(np.zeros((4, 4), np.float32), labels, K, np.random.default_rng(0))
    with pytest.raises(ContractError, match="NaN"):
        object_points(np.full((4, 4), np.nan, np.float32), labels, K, np.random.default_rng(0))
    with pytest.raises(ContractError, match="non-empty"):
        object_points(np.zeros((0,), np.float32), labels, K, np.random.default_rng(0))
