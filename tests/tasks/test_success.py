"""The rules that decide an episode (tasks.success), on plain joint states: success at exactly
the amount and not a hair short, progress from the episode's own start, a blow-up never a
success, other drawers held still."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.success import angle_success, progress, slide_success

pytestmark = pytest.mark.unit


def test_progress_is_measured_from_the_episodes_initial_state() -> None:
    assert progress([0.10, 0.05], [0.04, 0.0], 0) == pytest.approx(0.06)
    assert progress([0.10, 0.05], [0.04, 0.01], 1) == pytest.approx(0.04)
    assert progress(np.array([1.2]), np.array([1.2]), 0) == 0.0


def test_a_lid_opens_at_its_amount_and_not_short_of_it() -> None:
    amount = np.deg2rad(110.0)
    assert angle_success(amount, amount, False)
    assert angle_success(amount + 1e-6, amount, False)
    assert not angle_success(amount - np.deg2rad(0.5), amount, False)
    assert not angle_success(0.9 * amount, amount, False)  # 10 % short is short
    assert not angle_success(2 * amount, amount, True)  # a blow-up is never a success


def test_a_drawer_opens_by_its_amount_from_its_start_with_the_others_still() -> None:
    initial = [0.03, 0.0, 0.01]
    assert slide_success([0.18, 0.0, 0.01], initial, 0, 0.15, 0.02, False) == (True, 0.0)
    ok, _ = slide_success([0.17, 0.0, 0.01], initial, 0, 0.15, 0.02, False)
    assert not ok  # 0.14 m from where it started, though 0.17 m from closed
    ok, other = slide_success([0.18, 0.021, 0.01], initial, 0, 0.15, 0.02, False)
    assert not ok and other == pytest.approx(0.021)  # a neighbour pulled along
    ok, other = slide_success([0.18, 0.0, 0.0], initial, 0, 0.15, 0.02, False)
    assert ok and other == pytest.approx(0.01)  # a neighbour pushed back 1 cm is within 2 cm
    assert slide_success([0.18, 0.02, 0.01], initial, 0, 0.15, 0.02, False)[0]  # at the tolerance exactly
    assert not slide_success([0.18, 0.0, 0.01], initial, 0, 0.15, 0.02, True)[0]  # a blow-up
    assert slide_success([0.2], [0.05], 0, 0.15, 0.02, False) == (True, 0.0)  # a single drawer: no others


def test_the_rules_compute_in_double_precision_whatever_the_states_dtype() -> None:
    """The simulator's joint states may come as float32: the motion is their float64 difference,
    never a float32 one rounded again."""
    states, initial = np.array([0.1, 0.7], np.float32), np.array([0.3, 0.2], np.float32)
    exact = np.float64(states[0]) - np.float64(initial[0])
    assert np.float32(states[0] - initial[0]) != exact  # a float32 subtraction rounds
    assert progress(states, initial, 0) == exact
    _, other = slide_success(states, initial, 0, 0.15, 1.0, False)
    assert other == np.float64(states[1]) - np.float64(initial[1])
