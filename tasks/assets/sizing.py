"""How large real objects are: the scale range the PartNet-Mobility importer
(:mod:`tasks.assets.partnet`) writes into a mapping, since the dataset's models are normalised to
about unit size. Each category's real sizes, reach and joint dynamics are its importer rules'
(:mod:`tasks.assets.import_rules`)."""

from __future__ import annotations

import math

FREE_HINGE_OPENING = math.radians(140.0)
"""How far (rad) a hinge without limits (``continuous``) is taken to open from closed: the
middle of the procedural laptops' 130-150 degrees."""


def scale_range(
    real: tuple[float, float], raw: float, top: float, reach: float | None = None
) -> tuple[tuple[float, float], str]:
    """The scales that make an object as large as real ones.

    Args:
        real: (lowest, highest) real size of the measure, m.
        raw: The object's measure in its URDF, m.
        top: The highest child centre above the table in the URDF (cabinets: the top drawer), m.
        reach: The highest child centre above the table the robot reaches, m (None: no cut).

    Returns:
        (lowest, highest) scale and a note on how the range was cut (empty if it was not).
    """
    lo, hi = real
    if reach is None:
        return (lo / raw, hi / raw), ""
    # Never below lo / raw: a drawer's centre lies below the cabinet's top, and the reach
    # exceeds the smallest real height.
    s_hi = min(hi / raw, reach / top)
    note = f"; cut to a top drawer at most {reach:.2f} m above the table (the Panda's reach)" if s_hi < hi / raw else ""
    return (lo / raw, s_hi), note
