"""The policy's failure classification (policies.outcome.classify), case by case at its
thresholds, and as the episode record carries it."""

from __future__ import annotations

import numpy as np
import pytest

from policies.outcome import COLLISION_DISTANCE, FAILURE_CLASSES, GRASP_MISS_GAP, LID_MOVED_DEG, classify

pytestmark = pytest.mark.unit
MOVED = [0.0, 0.05, 0.1]


def test_a_success_has_no_failure_class_whatever_else_went_on() -> None:
    assert classify(True, "pull", MOVED, 0.2, 0.0, True) is None
    assert classify(True, "push", [0.0], None, None, False) is None


def test_a_blocked_hand_is_a_collision_for_either_strategy() -> None:
    for strategy in ("pull", "push"):
        assert classify(False, strategy, MOVED, COLLISION_DISTANCE + 1e-4, 0.01, False) == "collision"
        assert classify(False, strategy, [1.0], COLLISION_DISTANCE, 0.01, False) != "collision"  # at the limit: not
    assert classify(False, "pull", MOVED, None, 0.01, False) == "timeout"  # never got there: not measured


def test_a_drawer_grasp_that_closed_on_nothing_is_missed_and_one_that_let_go_slipped() -> None:
    assert classify(False, "pull", MOVED, 0.01, GRASP_MISS_GAP - 1e-4, False) == "missed_grasp"
    assert classify(False, "pull", MOVED, 0.01, GRASP_MISS_GAP, False) == "timeout"  # at the gap: held
    assert classify(False, "pull", MOVED, 0.01, GRASP_MISS_GAP - 1e-4, True) == "missed_grasp"  # missed comes first
    assert classify(False, "pull", MOVED, 0.01, 0.01, True) == "grasp_slipped"
    assert classify(False, "pull", MOVED, 0.01, None, True) == "grasp_slipped"
    assert classify(False, "pull", [0.0], 0.01, 0.01, False) == "timeout"  # a drawer never reads the lid's rule


def test_a_lid_that_hardly_moved_was_missed_and_one_that_moved_timed_out() -> None:
    little = [0.0, np.deg2rad(LID_MOVED_DEG) - 1e-4]
    assert classify(False, "push", little, 0.01, None, False) == "missed_grasp"
    assert classify(False, "push", [], 0.01, None, False) == "missed_grasp"  # no step at all
    assert classify(False, "push", [0.0, np.deg2rad(LID_MOVED_DEG)], 0.01, None, False) == "timeout"
    assert classify(False, "push", [0.0, 1.0, 0.2], 0.01, 0.0, True) == "timeout"  # the most it moved counts
    assert classify(False, "push", [0.0, 1.0], 0.01, 0.0, True) in FAILURE_CLASSES
