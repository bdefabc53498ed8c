"""Procedural drawer cabinets: a carcass (root part ``body``) and three stacked drawers.

Canonical frame of every part: x out of the front face, y to the left, z up; origin at the
centre of the part's amodal box. ``drawer_0`` is the top drawer, ``drawer_2`` the bottom one.
Each drawer slides along the body's +x on a prismatic joint (0 = closed) and carries a bar or
round handle standing proud of its front panel, with clearance behind it for the fingers. A
drawer's amodal box covers the whole rigid part, handle included: the handle's front is the
box's +x face, centred on it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from harness.contract.geometry import make_pose
from tasks.assets.common import box, capsule_y, uniform
from tasks.assets.spec import ArticulationSpec, Geom, Handle, JointSpec, LinkSpec

N_DRAWERS = 3
GAP = 0.003  # clearance between a drawer and the carcass, m
BODY_COLOR = (0.72, 0.62, 0.50, 1.0)
DRAWER_COLOR = (0.85, 0.80, 0.70, 1.0)


def sample_params(rng: np.random.Generator) -> dict[str, float | int | str]:
    """Draw one cabinet's parameters (metres, unless named otherwise)."""
    width = uniform(rng, 0.42, 0.66)
    weights = rng.uniform(0.85, 1.15, size=N_DRAWERS)
    return {
        "width": width,
        "depth": uniform(rng, 0.30, 0.44),
        "height": uniform(rng, 0.42, 0.60),
        "wall": uniform(rng, 0.012, 0.024),
        "plinth": uniform(rng, 0.08, 0.12),
        "front_thickness": uniform(rng, 0.014, 0.024),
        "slot_weight_0": float(weights[0]),
        "slot_weight_1": float(weights[1]),
        "slot_weight_2": float(weights[2]),
        "handle_shape": str(rng.choice(["bar", "round"])),
        "handle_length": uniform(rng, 0.10, min(0.24, width - 0.14)),
        "handle_thickness": uniform(rng, 0.012, 0.022),
        "handle_standoff": uniform(rng, 0.036, 0.05),
        "travel_fraction": uniform(rng, 0.70, 0.85),
        "friction": uniform(rng, 0.0, 0.05),
        "damping": uniform(rng, 1.0, 8.0),
    }


def _handle_geoms(p: dict[str, float | int | str], x_front: float) -> tuple[tuple[Geom, ...], Handle]:
    length = float(p["handle_length"])
    r = float(p["handle_thickness"]) / 2
    standoff = float(p["handle_standoff"])
    x_bar = x_front + standoff + r
    post = 0.012
    posts = tuple(
        box(
            (x_front + (standoff + 0.001) / 2, s * (length / 2 - post / 2), 0.0),
            ((standoff + 0.001) / 2, post / 2, post / 2),
        )
        for s in (-1.0, 1.0)
    )
    if p["handle_shape"] == "round":
        bar: Geom = capsule_y((x_bar, 0.0, 0.0), length / 2 - r, r)
    else:
        bar = box((x_bar, 0.0, 0.0), (r, length / 2, r), grasp=True)
    handle = Handle(
        part="",
        center=np.array([x_bar, 0.0, 0.0]),
        axis=np.array([0.0, 1.0, 0.0]),
        normal=np.array([1.0, 0.0, 0.0]),
        length=length - 2 * post,
        thickness=2 * r,
        clearance=standoff,
    )
    return (*posts, bar), handle


def carcass(params: dict[str, float | int | str]) -> list[Geom]:
    """The body's top, floor, plinth, sides and back (body frame: box centre, x out of the front)."""
    w, d, h = float(params["width"]), float(params["depth"]), float(params["height"])
    t, plinth = float(params["wall"]), float(params["plinth"])
    z_mid = -h / 2 + plinth + (h - plinth) / 2
    return [
        box((0, 0, h / 2 - t / 2), (d / 2, w / 2, t / 2)),  # top
        box((0, 0, -h / 2 + plinth + t / 2), (d / 2, w / 2, t / 2)),  # floor
        box((-0.02, 0, -h / 2 + plinth / 2), (d / 2 - 0.02, w / 2 - 0.01, plinth / 2)),  # plinth
        box((0, w / 2 - t / 2, z_mid), (d / 2, t / 2, (h - plinth) / 2)),  # left side
        box((0, -w / 2 + t / 2, z_mid), (d / 2, t / 2, (h - plinth) / 2)),  # right side
        box((-d / 2 + t / 2, 0, z_mid), (t / 2, w / 2 - t, (h - plinth) / 2 - t)),  # back
    ]


def add_drawer(
    params: dict[str, float | int | str],
    name: str,
    centre: np.ndarray,
    hx: float,
    hy: float,
    hz: float,
    links: list[LinkSpec],
    joints: list[JointSpec],
    handles: dict[str, Handle],
    depth: float,
) -> None:
    """Append one drawer (box of half-sizes hx, hy, hz centred at ``centre`` in the body frame
    without its handle) with its handle and prismatic joint. ``params["handle_z"]`` (optional)
    raises the handle by that fraction of the drawer's half height."""
    tf = float(params["front_thickness"])
    tw = 0.008
    geoms: list[Geom] = [
        box((hx - tf / 2, 0, 0), (tf / 2, hy, hz)),  # front panel
        box((-hx + tw / 2, 0, -0.15 * hz), (tw / 2, hy - tw, 0.85 * hz)),  # back
        box((0, 0, -hz + tw / 2), (hx, hy, tw / 2)),  # bottom
        box((0, hy - tw / 2, -0.15 * hz), (hx - tf, tw / 2, 0.85 * hz)),  # left
        box((0, -hy + tw / 2, -0.15 * hz), (hx - tf, tw / 2, 0.85 * hz)),  # right
    ]
    hgeoms, handle = _handle_geoms(params, hx)
    lift = float(params.get("handle_z", 0.0)) * hz
    if lift:  # only then: the classic cabinets' geometry stays bit for bit what it was
        up = np.array([0.0, 0.0, lift])
        hgeoms = tuple(dataclasses.replace(g, pose=make_pose(g.pose[:3, :3], g.pose[:3, 3] + up)) for g in hgeoms)
        handle = dataclasses.replace(handle, center=handle.center + up)
    # The amodal box of the rigid part includes the handle: shift the frame to its centre.
    half_protrusion = (float(params["handle_standoff"]) + float(params["handle_thickness"])) / 2
    shift = np.array([half_protrusion, 0.0, 0.0])
    all_geoms = tuple(
        dataclasses.replace(g, pose=make_pose(g.pose[:3, :3], g.pose[:3, 3] - shift)) for g in (*geoms, *hgeoms)
    )
    links.append(LinkSpec(name, all_geoms, np.array([hx + half_protrusion, hy, hz]), DRAWER_COLOR, density=300.0))
    handles[name] = dataclasses.replace(handle, part=name, center=handle.center - shift)
    centre = centre + shift
    joints.append(
        JointSpec(
            parent="body",
            child=name,
            type="prismatic",
            pose_in_parent=make_pose(None, centre),
            pose_in_child=np.eye(4),
            limits=(0.0, float(params["travel_fraction"]) * depth),
            friction=float(params["friction"]),
            damping=float(params["damping"]),
        )
    )


def build_spec(params: dict[str, float | int | str], instance_id: str) -> ArticulationSpec:
    """The cabinet described by ``params`` (see :func:`sample_params`)."""
    w, d, h = float(params["width"]), float(params["depth"]), float(params["height"])
    t, plinth = float(params["wall"]), float(params["plinth"])
    body_geoms = carcass(params)
    z_lo, z_hi = -h / 2 + plinth + t, h / 2 - t
    weights = np.array([float(params[f"slot_weight_{i}"]) for i in range(N_DRAWERS)])
    slots = (z_hi - z_lo - (N_DRAWERS - 1) * t) * weights / weights.sum()
    links = [LinkSpec("body", (), np.array([d / 2, w / 2, h / 2]), BODY_COLOR)]
    joints: list[JointSpec] = []
    handles: dict[str, Handle] = {}
    top = z_hi
    for i in range(N_DRAWERS):
        s_hi, s_lo = top, top - slots[i]
        if i < N_DRAWERS - 1:
            body_geoms.append(box((t / 2, 0, s_lo - t / 2), ((d - t) / 2, w / 2 - t, t / 2)))  # divider
        top = s_lo - t
        x0, x1 = -d / 2 + t + GAP, d / 2
        hy, hz = w / 2 - t - GAP, (s_hi - s_lo) / 2 - GAP
        centre = np.array([(x0 + x1) / 2, 0.0, (s_hi + s_lo) / 2])
        add_drawer(params, f"drawer_{i}", centre, (x1 - x0) / 2, hy, hz, links, joints, handles, d)
    links[0] = LinkSpec("body", tuple(body_geoms), links[0].extents, BODY_COLOR, density=500.0)
    return ArticulationSpec("drawer", instance_id, tuple(links), tuple(joints), handles, dict(params))


def generate(rng: np.random.Generator, instance_id: str) -> ArticulationSpec:
    """One random cabinet: :func:`build_spec` of :func:`sample_params`."""
    return build_spec(sample_params(rng), instance_id)
