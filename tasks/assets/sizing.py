"""How large real objects are and how their joints behave: the facts the PartNet-Mobility
importer (:mod:`tasks.assets.partnet`) writes into a mapping, since the dataset's models are
normalised to about unit size and its joints carry no dynamics."""

from __future__ import annotations

import math

SIZES: dict[str, tuple[str, int, tuple[float, float]]] = {
    # Real laptops are 0.30-0.40 m wide (13 to 17 inch); PartNet-Mobility's are about 1.1-1.5.
    "laptop": ("width", 1, (0.30, 0.40)),
    # Kitchen base and wall cabinets are 0.5-0.9 m tall; PartNet-Mobility's about 1.2-1.3 m. The
    # Panda does not reach the top drawers of the tall ones: see DRAWER_REACH.
    "drawer": ("height", 2, (0.50, 0.90)),
}
"""Per category: the measure, its canonical axis on the root part, and its real range, m."""
DRAWER_REACH = 0.60
"""Highest drawer centre above the table (m) a cabinet is scaled to: the Panda on its pedestal
planned every drawer up to 0.66 m in the task's placements but one set 0.3 m deep, none above
0.69 m. A cabinet's scale range is cut so its top drawer stays at or below this."""
JOINT_DYNAMICS: dict[str, dict[str, float]] = {
    # A lid of 0.5-2 kg (density 1000 at the laptop scales) held by friction 1.0 stays within
    # 0.5 deg of 30-100 deg for 2 s; 0.5 lets it sag 6 deg from 30 and none of these dataset
    # hinges hold it at all (friction 0 shuts it). The procedural laptops use 0.3-0.8 and 0.5-1.5.
    "laptop": {"friction": 1.0, "damping": 1.0},
    # The procedural drawers' middle values (friction 0-0.05, damping 1-8 N s/m).
    "drawer": {"friction": 0.02, "damping": 3.0},
}
"""Per category: the friction and damping written for every target joint."""
FREE_HINGE_OPENING = math.radians(140.0)
"""How far (rad) a laptop hinge without limits (``continuous``) is taken to open from closed:
the middle of the procedural laptops' 130-150 degrees."""


def scale_range(category: str, raw: float, top: float) -> tuple[tuple[float, float], str]:
    """The scales that make an object of ``category`` as large as real ones.

    Args:
        category: ``laptop`` or ``drawer``.
        raw: The object's :data:`SIZES` measure in its URDF, m.
        top: The highest child centre above the table in the URDF (cabinets: the top drawer), m.

    Returns:
        (lowest, highest) scale and a note on how the range was cut (empty if it was not).
    """
    _, _, (lo, hi) = SIZES[category]
    if category != "drawer":
        return (lo / raw, hi / raw), ""
    # Never below lo / raw: a drawer's centre lies below the cabinet's top, and DRAWER_REACH
    # exceeds the smallest real height.
    s_hi = min(hi / raw, DRAWER_REACH / top)
    note = (
        f"; cut to a top drawer at most {DRAWER_REACH:.2f} m above the table (the Panda's reach)"
        if s_hi < hi / raw
        else ""
    )
    return (lo / raw, s_hi), note
