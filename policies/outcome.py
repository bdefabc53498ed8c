"""How the grasp-and-pull policy classifies an episode that did not open the part.

:func:`classify` takes what the policy observed of its own execution (never ground truth) and
returns one of :data:`FAILURE_CLASSES`, or None for a success:

- ``no_ik_solution``: no approach the strategy allows has an IK solution (nothing moved; raised
  at planning, not classified here);
- ``collision``: the hand ended more than :data:`COLLISION_DISTANCE` from the grasp point it was
  sent to (something blocked it);
- ``missed_grasp``: drawers and doors: the fingers closed on nothing (a gap under
  :data:`GRASP_MISS_GAP` after closing); lids: the lid moved less than :data:`LID_MOVED_DEG`;
- ``grasp_slipped``: drawers and doors: the fingers held the handle after closing, then lost it
  while pulling or swinging;
- ``timeout``: anything else that did not open the part in time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

FAILURE_CLASSES: tuple[str, ...] = ("no_ik_solution", "collision", "missed_grasp", "grasp_slipped", "timeout")
GRASP_MISS_GAP = 0.002  # m: a finger gap below this after closing holds nothing
COLLISION_DISTANCE = 0.03  # m: the hand this far from its grasp point was blocked
LID_MOVED_DEG = 5.0  # a lid moved less than this was never caught


def classify(
    success: bool,
    strategy: str,
    progress: Sequence[float],
    grasp_error: float | None,
    gap_after_grasp: float | None,
    slipped: bool,
) -> str | None:
    """The episode's failure class (module doc), or None when it succeeded.

    Args:
        success: The task's verdict.
        strategy: ``pull`` (a drawer's handle), ``swing`` (a door's) or ``push_arc`` (a lid).
        progress: The target's motion from its initial state per control step (m or rad).
        grasp_error: How far (m) the hand ended from the grasp point it was sent to; None if it
            never got there.
        gap_after_grasp: The finger gap (m) after closing on the handle; None if it never closed.
        slipped: The fingers held the handle after closing and lost it while pulling.
    """
    if success:
        return None
    if grasp_error is not None and grasp_error > COLLISION_DISTANCE:
        return "collision"
    if strategy in ("pull", "swing"):
        if gap_after_grasp is not None and gap_after_grasp < GRASP_MISS_GAP:
            return "missed_grasp"
        if slipped:
            return "grasp_slipped"
    elif max(progress, default=0.0) < np.deg2rad(LID_MOVED_DEG):
        return "missed_grasp"
    return "timeout"
