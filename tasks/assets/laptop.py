"""Procedural laptops: a ``base`` (root part) and a ``lid`` on a revolute hinge.

Canonical frame of both parts: x towards the user (away from the hinge), y to the left, z up;
origin at the centre of the part's amodal box. With the lid closed (state 0) the lid's axes
equal the base's. The hinge runs along the base's back edge; its axis is -y, so a positive
angle lifts the lid's free edge. Real hinges hold the lid by friction, and so do these.
"""

from __future__ import annotations

import numpy as np

from harness.contract.geometry import make_pose, rot_z
from tasks.assets.common import box, uniform
from tasks.assets.spec import ArticulationSpec, Handle, JointSpec, LinkSpec

BASE_COLOR = (0.30, 0.32, 0.36, 1.0)
LID_COLOR = (0.55, 0.58, 0.62, 1.0)


def sample_params(rng: np.random.Generator) -> dict[str, float | int | str]:
    """Draw one laptop's parameters (metres and radians)."""
    depth = uniform(rng, 0.19, 0.26)
    return {
        "width": uniform(rng, 0.28, 0.38),
        "depth": depth,
        "base_thickness": uniform(rng, 0.014, 0.026),
        "lid_thickness": uniform(rng, 0.006, 0.011),
        "lid_depth_ratio": uniform(rng, 0.95, 1.0),
        "hinge_inset": uniform(rng, 0.0, 0.012),
        "hinge_lift": uniform(rng, 0.001, 0.004),
        "upper_limit": uniform(rng, np.deg2rad(130), np.deg2rad(150)),
        "friction": uniform(rng, 0.3, 0.8),
        "damping": uniform(rng, 0.5, 1.5),
    }


def build_spec(params: dict[str, float | int | str], instance_id: str) -> ArticulationSpec:
    """The laptop described by ``params`` (see :func:`sample_params`)."""
    w, d = float(params["width"]), float(params["depth"])
    tb, tl = float(params["base_thickness"]), float(params["lid_thickness"])
    dl = d * float(params["lid_depth_ratio"])
    pivot = np.array([-d / 2 + float(params["hinge_inset"]), 0.0, tb / 2 + float(params["hinge_lift"])])
    lid_centre = pivot + np.array([dl / 2, 0.0, tl / 2])
    base = LinkSpec(
        "base", (box((0, 0, 0), (d / 2, w / 2, tb / 2)),), np.array([d / 2, w / 2, tb / 2]), BASE_COLOR, 600.0
    )
    lid = LinkSpec(
        "lid", (box((0, 0, 0), (dl / 2, w / 2, tl / 2)),), np.array([dl / 2, w / 2, tl / 2]), LID_COLOR, 500.0
    )
    r_joint = rot_z(-np.pi / 2)  # joint x axis = -y of the base
    joint = JointSpec(
        parent="base",
        child="lid",
        type="revolute",
        pose_in_parent=make_pose(r_joint, pivot),
        pose_in_child=make_pose(r_joint, pivot - lid_centre),
        limits=(0.0, float(params["upper_limit"])),
        friction=float(params["friction"]),
        damping=float(params["damping"]),
    )
    handle = Handle(
        part="lid",
        center=np.array([dl / 2, 0.0, 0.0]),
        axis=np.array([0.0, 1.0, 0.0]),
        normal=np.array([1.0, 0.0, 0.0]),
        length=0.5 * w,
        thickness=tl,
        clearance=0.0,
    )
    return ArticulationSpec("laptop", instance_id, (base, lid), (joint,), {"lid": handle}, dict(params))


def generate(rng: np.random.Generator, instance_id: str) -> ArticulationSpec:
    """One random laptop: :func:`build_spec` of :func:`sample_params`."""
    return build_spec(sample_params(rng), instance_id)
