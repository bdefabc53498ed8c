"""Part labels and captures (tasks.sensing), without a simulator."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.sensing import CAMERA, Capture, part_labels

pytestmark = pytest.mark.unit


def test_part_labels_map_link_ids_and_mark_the_rest() -> None:
    seg = np.array([[0, 7, 7], [9, 3, 11]], dtype=np.int32)
    labels = part_labels(seg, {7: 0, 11: 1, 3: 2})
    assert labels.dtype == np.int16
    np.testing.assert_array_equal(labels, [[-1, 0, 0], [-1, 2, 1]])
    np.testing.assert_array_equal(part_labels(seg, {}), np.full(seg.shape, -1))


def test_capture_mask_is_the_labelled_pixels() -> None:
    labels = np.array([[-1, 0], [1, -1]], dtype=np.int16)
    cap = Capture(np.ones((2, 2), np.float32), labels, np.eye(3), np.eye(4))
    np.testing.assert_array_equal(cap.mask, [[False, True], [True, False]])
    assert CAMERA == "depth_camera"
