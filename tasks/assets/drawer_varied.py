"""Procedural cabinets of varied layout (the ``varied/...`` splits): one to four drawers, stacked
or two side by side, over a door or not, with bar, round or knob handles set at varied heights,
thin or thick fronts, in a wider range of sizes than the classic three-drawer cabinets of
:mod:`tasks.assets.drawer` (whose splits stay as they were).

Layouts, drawn uniformly:

- ``stack``: 1-4 full-width drawers, one above the other;
- ``pair``: two drawers side by side at the top, then 0-2 full-width drawers below them;
- ``door``: 1-2 drawer rows (the top one a pair with probability 0.3) over a door that fills
  45-70 % of the carcass's inner height. The door is part of the body (it never opens, as the
  kept-closed doors of imported cabinets), a panel with a knob near one side.

Drawers are named by the rules of ``docs/parts.md``: top to bottom, then left to right as seen
from the front (ascending body y). Every drawer opens far enough for the task (travel 70-85 % of
a carcass at least 0.30 m deep) and every top drawer stays within the Panda's reach (height at
most 0.66 m). A flush front without a handle is not drawn: the grasp-and-pull policy has no
way to open one, so it would measure nothing about an estimator.
"""

from __future__ import annotations

import numpy as np

from tasks.assets.common import box, uniform
from tasks.assets.drawer import BODY_COLOR, GAP, add_drawer, carcass, sample_params
from tasks.assets.spec import ArticulationSpec, Geom, Handle, JointSpec, LinkSpec

LAYOUTS = ("stack", "pair", "door")
MAX_DRAWERS = 4


def sample_varied_params(rng: np.random.Generator) -> dict[str, float | int | str]:
    """Draw one varied cabinet's parameters (the classic ones, then the layout's)."""
    p = sample_params(rng)
    width = uniform(rng, 0.40, 0.80)
    p.update(
        width=width,
        depth=uniform(rng, 0.30, 0.48),
        height=uniform(rng, 0.42, 0.66),
        front_thickness=uniform(rng, 0.010, 0.024),
        slot_weight_3=float(rng.uniform(0.85, 1.15)),
    )
    layout = str(rng.choice(LAYOUTS))
    pair, door = False, 0.0
    if layout == "stack":
        rows = int(rng.integers(1, 5))
    elif layout == "pair":
        pair, rows = True, int(rng.integers(1, 4))
    else:
        rows, door, pair = int(rng.integers(1, 3)), uniform(rng, 0.45, 0.70), bool(rng.random() < 0.3)
    shape = str(rng.choice(["bar", "round", "knob"]))
    p.update(
        layout=layout,
        rows=rows,
        pair_top=int(pair),
        door_fraction=door,
        handle_shape="bar" if shape == "knob" else shape,
        handle_length=uniform(rng, 0.025, 0.04) if shape == "knob" else p["handle_length"],
        handle_z=uniform(rng, -0.4, 0.4) if rng.random() < 0.5 else 0.0,
    )
    return p


def _door(params: dict[str, float | int | str], z_lo: float, z_hi: float) -> list[Geom]:
    """A closed door over the carcass's opening from ``z_lo`` to ``z_hi``: a panel and a knob."""
    w, d, t = float(params["width"]), float(params["depth"]), float(params["wall"])
    tf = float(params["front_thickness"])
    hz = (z_hi - z_lo) / 2 - GAP
    zc = (z_hi + z_lo) / 2
    knob = (d / 2 + 0.015, -(w / 2 - t - 0.05), zc + 0.3 * hz)
    return [box((d / 2 - tf / 2, 0, zc), (tf / 2, w / 2 - t - GAP, hz)), box(knob, (0.015, 0.012, 0.012))]


def build_varied_spec(params: dict[str, float | int | str], instance_id: str) -> ArticulationSpec:
    """The cabinet described by ``params`` (see :func:`sample_varied_params`)."""
    w, d, h = float(params["width"]), float(params["depth"]), float(params["height"])
    t, plinth = float(params["wall"]), float(params["plinth"])
    rows, pair = int(params["rows"]), bool(params["pair_top"])
    body_geoms = carcass(params)
    z_lo, z_hi = -h / 2 + plinth + t, h / 2 - t
    door = float(params["door_fraction"])
    if door > 0:
        z_door = z_lo + door * (z_hi - z_lo)
        body_geoms += _door(params, z_lo, z_door)
        body_geoms.append(box((t / 2, 0, z_door + t / 2), ((d - t) / 2, w / 2 - t, t / 2)))  # divider
        z_lo = z_door + t
    weights = np.array([float(params[f"slot_weight_{i}"]) for i in range(rows)])
    slots = (z_hi - z_lo - (rows - 1) * t) * weights / weights.sum()
    links = [LinkSpec("body", (), np.array([d / 2, w / 2, h / 2]), BODY_COLOR)]
    joints: list[JointSpec] = []
    handles: dict[str, Handle] = {}
    x0, x1 = -d / 2 + t + GAP, d / 2
    top = z_hi
    centres_y: tuple[float, ...]
    for r in range(rows):
        s_hi, s_lo = top, top - slots[r]
        if r < rows - 1:
            body_geoms.append(box((t / 2, 0, s_lo - t / 2), ((d - t) / 2, w / 2 - t, t / 2)))  # divider
        top = s_lo - t
        hz, zc = (s_hi - s_lo) / 2 - GAP, (s_hi + s_lo) / 2
        if r == 0 and pair:
            body_geoms.append(box((t / 2, 0, zc), ((d - t) / 2, t / 2, (s_hi - s_lo) / 2)))  # upright
            hy = (w / 2 - t - t / 2) / 2 - GAP
            centres_y = (-(t / 2 + GAP + hy), t / 2 + GAP + hy)  # viewer's left (-y) first
        else:
            hy, centres_y = w / 2 - t - GAP, (0.0,)
        for yc in centres_y:
            per = dict(params, handle_length=min(float(params["handle_length"]), 2 * hy - 0.06))
            name = f"drawer_{len(joints)}"
            add_drawer(per, name, np.array([(x0 + x1) / 2, yc, zc]), (x1 - x0) / 2, hy, hz, links, joints, handles, d)
    if not 1 <= len(joints) <= MAX_DRAWERS:
        raise ValueError(f"{instance_id}: {len(joints)} drawers, outside 1..{MAX_DRAWERS}")
    links[0] = LinkSpec("body", tuple(body_geoms), links[0].extents, BODY_COLOR, density=500.0)
    return ArticulationSpec("drawer", instance_id, tuple(links), tuple(joints), handles, dict(params))


def generate_varied(rng: np.random.Generator, instance_id: str) -> ArticulationSpec:
    """One random varied cabinet: :func:`build_varied_spec` of :func:`sample_varied_params`."""
    return build_varied_spec(sample_varied_params(rng), instance_id)
