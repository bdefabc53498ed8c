"""What decides an episode in the tasks' own terms: progress and success from joint states.

The tasks' ``evaluate`` reads the simulator and calls these; they take plain numbers so that the
rules themselves are tested (and mutation-tested) without a simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike


def progress(states: ArrayLike, initial: ArrayLike, index: int) -> float:
    """How far joint ``index`` has moved from the episode's initial state (m or rad)."""
    return float(np.subtract(states, initial, dtype=np.float64)[index])


def slide_success(
    states: ArrayLike, initial: ArrayLike, index: int, amount: float, other_tolerance: float, unstable: bool
) -> tuple[bool, float]:
    """(success, the largest motion of any other joint): joint ``index`` opened by at least
    ``amount`` from its initial state, no other joint moved by more than ``other_tolerance``, and
    the simulation did not blow up."""
    delta = np.subtract(states, initial, dtype=np.float64)
    others = np.delete(np.abs(delta), index)
    other_motion = float(others.max()) if others.size else 0.0
    return bool(delta[index] >= amount and other_motion <= other_tolerance and not unstable), other_motion


def angle_success(angle: float, amount: float, unstable: bool) -> bool:
    """A hinge at ``angle`` (rad from closed) counts as opened when it reaches ``amount`` and the
    simulation did not blow up."""
    return bool(angle >= amount and not unstable)


SuccessRule = Callable[[ArrayLike, ArrayLike, int, float, bool, Mapping[str, float]], tuple[bool, dict[str, float]]]
"""What a category kit's ``success`` names: ``rule(states, initial, index, amount, unstable,
options) -> (success, extra info values)``, over every joint's state (0 = closed) now and at the
start, the target joint's index, the opening that counts and the task's own options."""


def slide_rule(
    states: ArrayLike, initial: ArrayLike, index: int, amount: float, unstable: bool, options: Mapping[str, float]
) -> tuple[bool, dict[str, float]]:
    """The drawer kit's rule: :func:`slide_success` with the task's ``other_tolerance``; the
    extra value is ``other_motion``."""
    ok, other = slide_success(states, initial, index, amount, float(options["other_tolerance"]), unstable)
    return ok, {"other_motion": other}


def lid_rule(
    states: ArrayLike, initial: ArrayLike, index: int, amount: float, unstable: bool, options: Mapping[str, float]
) -> tuple[bool, dict[str, float]]:
    """The laptop kit's rule: :func:`angle_success` on the lid's angle from closed, which is
    the extra value ``lid_angle``."""
    angle = float(np.asarray(states, dtype=np.float64)[index])
    return angle_success(angle, amount, unstable), {"lid_angle": angle}


def door_rule(
    states: ArrayLike, initial: ArrayLike, index: int, amount: float, unstable: bool, options: Mapping[str, float]
) -> tuple[bool, dict[str, float]]:
    """The door kit's rule: :func:`angle_success` on the door's angle from closed, which is the
    extra value ``door_angle``."""
    angle = float(np.asarray(states, dtype=np.float64)[index])
    return angle_success(angle, amount, unstable), {"door_angle": angle}
