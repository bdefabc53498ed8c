"""Procedural hinged-door appliances: a hollow body (root part ``body``) and one ``door``.

Four kinds, at the real sizes of their countertop versions: a microwave (a door beside a
control panel, hinged at its left or right edge), a safe (a door over the whole front, hinged
left or right), and an oven or a dishwasher (hinged at the bottom, the door coming down).

Canonical frame of both parts: x out of the front face, y to the left as the object faces you
(ascending y runs left to right as seen from the front), z up; origin at the centre of the
part's amodal box, so the door's box covers its panel and its handle. With the door closed
(state 0) the door's axes equal the body's. The hinge runs along the door's back edge on its
hinge side, its axis chosen so that a positive angle swings the free edge out of the front
(+z for a hinge on the +y side, -z on the -y side, +y at the bottom). The handle is a bar
parallel to the hinge near the free edge, standing proud of the panel (``bar``) or short
(``knob``); the hinge's friction holds the door where it is left, as real hinges and springs do.
"""

from __future__ import annotations

import numpy as np

from harness.contract.geometry import make_pose
from tasks.assets.common import box, capsule_y, uniform
from tasks.assets.spec import ArticulationSpec, Geom, Handle, JointSpec, LinkSpec

KINDS: dict[str, dict[str, tuple[float, float]]] = {
    # (width, height, depth) ranges, m; hinge sides drawn per kind
    "microwave": {"width": (0.44, 0.56), "height": (0.26, 0.34), "depth": (0.34, 0.42)},
    "safe": {"width": (0.30, 0.44), "height": (0.30, 0.42), "depth": (0.30, 0.40)},
    "oven": {"width": (0.40, 0.54), "height": (0.26, 0.36), "depth": (0.32, 0.40)},
    "dishwasher": {"width": (0.42, 0.55), "height": (0.40, 0.48), "depth": (0.40, 0.48)},
}
"""The kinds and their sizes: countertop microwaves, ovens and dishwashers, and small safes."""
HINGES: dict[str, tuple[str, ...]] = {
    "microwave": ("left", "right"),
    "safe": ("left", "right"),
    "oven": ("bottom",),
    "dishwasher": ("bottom",),
}
GAP = 0.003  # between the door and the body's front, m
BODY_COLOR = (0.82, 0.83, 0.85, 1.0)
DOOR_COLOR = (0.25, 0.27, 0.30, 1.0)


def sample_params(rng: np.random.Generator) -> dict[str, float | int | str]:
    """Draw one appliance's parameters (metres and radians, unless named otherwise)."""
    kind = str(rng.choice(sorted(KINDS)))
    size = {k: uniform(rng, *v) for k, v in KINDS[kind].items()}
    hinge = str(rng.choice(HINGES[kind]))
    return {
        "kind": kind,
        **size,
        "hinge": hinge,
        "wall": uniform(rng, 0.014, 0.024),
        "panel_share": uniform(rng, 0.68, 0.78) if kind == "microwave" else 1.0,
        "door_thickness": uniform(rng, 0.018, 0.03),
        "handle_shape": str(rng.choice(["bar", "knob"])),
        "handle_length": uniform(rng, 0.10, 0.18),
        "handle_thickness": uniform(rng, 0.012, 0.02),
        "handle_standoff": uniform(rng, 0.035, 0.05),
        "handle_inset": uniform(rng, 0.035, 0.06),
        "upper_limit": uniform(rng, np.deg2rad(85), np.deg2rad(95))
        if hinge == "bottom"
        else uniform(rng, np.deg2rad(100), np.deg2rad(130)),
        # a door hinged at its bottom stays shut and falls open once past about 30 degrees, as
        # a dishwasher's does; one hinged beside it swings freely
        "friction": uniform(rng, 0.05, 0.1) if hinge == "bottom" else uniform(rng, 0.02, 0.1),
        "damping": uniform(rng, 0.3, 1.0),
    }


def _body(w: float, h: float, d: float, t: float, panel: float, hinge: str, lift: float) -> tuple[Geom, ...]:
    """A box open at the front: top, a plinth ``lift`` tall (the door swings clear of the table
    above it), sides, back, and for a microwave the control panel beside the door (on the side
    away from the hinge's, ``panel`` the door's share)."""
    geoms = [
        box((0, 0, h / 2 - t / 2), (d / 2, w / 2, t / 2)),
        box((0, 0, -h / 2 + lift / 2), (d / 2, w / 2, lift / 2)),
        box((0, w / 2 - t / 2, 0), (d / 2, t / 2, h / 2 - t)),
        box((0, -w / 2 + t / 2, 0), (d / 2, t / 2, h / 2 - t)),
        box((-d / 2 + t / 2, 0, 0), (t / 2, w / 2 - t, h / 2 - t)),
    ]
    if panel < 1.0:
        side = 1.0 if hinge == "left" else -1.0  # the control panel is on the free edge's side
        pw = (1.0 - panel) * w
        geoms.append(box((0, side * (w / 2 - pw / 2), 0), (d / 2, pw / 2, h / 2 - t)))
    return tuple(geoms)


def _handle(p: dict[str, float | int | str], hinge: str, span: float, front: float) -> tuple[tuple[Geom, ...], Handle]:
    """The handle's geoms and annotation in the door panel's frame (panel centre at the origin,
    its front face at x = ``front``; ``span`` the panel's half size across the hinge)."""
    r = float(p["handle_thickness"]) / 2
    standoff = float(p["handle_standoff"])
    length = float(p["handle_length"]) if p["handle_shape"] == "bar" else 0.045
    inset = float(p["handle_inset"])
    x_bar = front + standoff + r
    post = 0.012
    if hinge == "bottom":  # across the top of the door
        centre = np.array([x_bar, 0.0, span - inset])
        along = np.array([0.0, 1.0, 0.0])
        bar = capsule_y(tuple(centre), length / 2 - r, r)
        posts = tuple(
            box((front + standoff / 2, s * (length / 2 - post / 2), centre[2]), (standoff / 2, post / 2, post / 2))
            for s in (-1.0, 1.0)
        )
    else:  # upright, beside the free edge (on the +y side for a hinge on the left, -y for the right)
        y = (1.0 if hinge == "left" else -1.0) * (span - inset)
        centre = np.array([x_bar, y, 0.0])
        along = np.array([0.0, 0.0, 1.0])
        bar = box(tuple(centre), (r, r, length / 2), grasp=True)
        posts = tuple(
            box((front + standoff / 2, y, s * (length / 2 - post / 2)), (standoff / 2, post / 2, post / 2))
            for s in (-1.0, 1.0)
        )
    handle = Handle("door", centre, along, np.array([1.0, 0.0, 0.0]), length - 2 * post, 2 * r, standoff)
    return (*posts, bar), handle


def build_spec(params: dict[str, float | int | str], instance_id: str) -> ArticulationSpec:
    """The appliance described by ``params`` (see :func:`sample_params`)."""
    w, h, d = float(params["width"]), float(params["height"]), float(params["depth"])
    t, hinge = float(params["wall"]), str(params["hinge"])
    panel, td = float(params["panel_share"]), float(params["door_thickness"])
    # the door covers the front above the plinth (less the control panel), clear of the table
    # by more than its thickness, so a door hinged at its bottom swings down without meeting it
    lift = td + 0.015
    body = LinkSpec("body", _body(w, h, d, t, panel, hinge, lift), np.array([d / 2, w / 2, h / 2]), BODY_COLOR, 500.0)
    dw, dh, z_door = panel * w, h - lift, lift / 2
    y_door = 0.0 if panel >= 1.0 else (w / 2 - dw / 2) * (-1.0 if hinge == "left" else 1.0)
    span = dh / 2 if hinge == "bottom" else dw / 2
    protrude = float(params["handle_standoff"]) + float(params["handle_thickness"])
    hgeoms, handle = _handle(params, hinge, span, td / 2)
    shift = np.array([protrude / 2, 0.0, 0.0])  # the door's box centre lies ahead of its panel's
    panel_geom = box(tuple(-shift), (td / 2, dw / 2, dh / 2))
    moved = tuple(Geom(g.shape, g.half_size, make_pose(g.pose[:3, :3], g.pose[:3, 3] - shift), g.grasp) for g in hgeoms)
    door = LinkSpec("door", (panel_geom, *moved), np.array([td / 2 + protrude / 2, dw / 2, dh / 2]), DOOR_COLOR, 300.0)
    centre = np.array([d / 2 + GAP + td / 2, y_door, z_door]) + shift  # the door's box centre, body frame
    panel_centre = centre - shift
    if hinge == "bottom":
        axis, pivot = np.array([0.0, 1.0, 0.0]), panel_centre + np.array([-td / 2, 0.0, -dh / 2])
    else:
        s = -1.0 if hinge == "left" else 1.0  # the hinge's edge: -y for a left hinge (the viewer's left)
        axis, pivot = np.array([0.0, 0.0, s]), panel_centre + np.array([-td / 2, s * dw / 2, 0.0])
    rot = _frame_of_axis(axis)
    joint = JointSpec(
        parent="body",
        child="door",
        type="revolute",
        pose_in_parent=make_pose(rot, pivot),
        pose_in_child=make_pose(rot, pivot - centre),
        limits=(0.0, float(params["upper_limit"])),
        friction=float(params["friction"]),
        damping=float(params["damping"]),
    )
    handle = Handle(
        "door", handle.center - shift, handle.axis, handle.normal, handle.length, handle.thickness, handle.clearance
    )
    return ArticulationSpec("door", instance_id, (body, door), (joint,), {"door": handle}, dict(params))


def _frame_of_axis(axis: np.ndarray) -> np.ndarray:
    """A rotation whose x column is ``axis`` (a joint frame: x is the motion axis)."""
    x = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(x, helper)
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def generate(rng: np.random.Generator, instance_id: str) -> ArticulationSpec:
    """One random appliance: :func:`build_spec` of :func:`sample_params`."""
    return build_spec(sample_params(rng), instance_id)
