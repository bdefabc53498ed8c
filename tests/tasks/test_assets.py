"""Procedural assets and instance splits (tasks.assets)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from harness.contract import CategorySpec
from tasks.assets import drawer, laptop
from tasks.assets.asset import ProceduralAsset
from tasks.assets.common import bounds_half_extents
from tasks.assets.splits import SPLIT_BASE, SPLIT_SIZE, SplitError, instance_seed, make_instance
from tasks.base import episode_instance
from tasks.kits import DRAWER, LAPTOP

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("category", ["drawer", "laptop"])
def test_generators_are_pure_functions_of_the_seed(category: str) -> None:
    a, b = make_instance(category, "train", 7), make_instance(category, "train", 7)
    assert a.params == b.params
    for la, lb in zip(a.links, b.links, strict=True):
        for ga, gb in zip(la.geoms, lb.geoms, strict=True):
            np.testing.assert_array_equal(ga.pose, gb.pose)
    assert make_instance(category, "train", 8).params != a.params


def test_splits_are_disjoint() -> None:
    ranges = sorted((SPLIT_BASE[s], SPLIT_BASE[s] + SPLIT_SIZE[s]) for s in SPLIT_BASE)
    for (_, hi), (lo, _) in itertools.pairwise(ranges):
        assert hi <= lo
    assert instance_seed("drawer", "test", 0) != instance_seed("drawer", "train", 0)
    with pytest.raises(SplitError, match="choose one of"):
        make_instance("drawer", "holdout", 0)
    with pytest.raises(SplitError, match="outside split"):
        make_instance("laptop", "test", SPLIT_SIZE["test"])


@pytest.mark.parametrize("category", ["drawer", "laptop"])
def test_hundred_seeds_give_twenty_distinct_instances(category: str) -> None:
    ids = {episode_instance(seed, "test") for seed in range(100)}
    params = {tuple(sorted(make_instance(category, "test", i).params.items())) for i in ids}
    assert len(params) >= 20


@pytest.mark.parametrize("index", range(20))
def test_drawer_geometry_is_graspable_and_consistent(index: int) -> None:
    spec = make_instance("drawer", "val", index)
    body = spec.link("body")
    centre, half = bounds_half_extents(body.geoms)
    np.testing.assert_allclose(centre, 0.0, atol=1e-9)
    np.testing.assert_allclose(half, body.extents, atol=1e-9)
    z_ranges = []
    for joint in spec.joints:
        link = spec.link(joint.child)
        c = joint.pose_in_parent[:3, 3]
        # the closed drawer lies inside the carcass but for its handle, which stands proud
        handle = spec.handles[joint.child]
        protrusion = handle.clearance + handle.thickness
        assert np.all(np.abs(c[1:]) + link.extents[1:] <= body.extents[1:] + 1e-9)
        assert c[0] + link.extents[0] == pytest.approx(body.extents[0] + protrusion)
        g_centre, g_half = bounds_half_extents(link.geoms)
        np.testing.assert_allclose(g_centre[0] + g_half[0], link.extents[0], atol=1e-9)  # handle front = box front
        assert handle.center[0] + handle.thickness / 2 == pytest.approx(link.extents[0])
        z_ranges.append((c[2] - link.extents[2], c[2] + link.extents[2]))
        assert handle.clearance >= 0.035  # room for a Panda finger behind the bar
        assert handle.thickness < 0.06  # fits the gripper's 8 cm opening with margin
        assert joint.limits[1] >= 0.15 + 0.04  # success distance beyond the largest start
    z_ranges.sort()
    for (_, hi), (lo, _) in itertools.pairwise(z_ranges):
        assert hi < lo  # drawers do not overlap


@pytest.mark.parametrize("index", range(20))
def test_laptop_lid_closes_onto_the_base(index: int) -> None:
    spec = make_instance("laptop", "val", index)
    base, lid = spec.link("base"), spec.link("lid")
    joint = spec.joints[0]
    lid_centre = joint.pose_in_parent[:3, 3] - joint.pose_in_child[:3, 3]
    assert lid_centre[2] - lid.extents[2] >= base.extents[2]  # the closed lid rests above the base
    assert joint.pose_in_parent[:3, 0] @ np.array([0.0, -1.0, 0.0]) == pytest.approx(1.0)
    assert np.rad2deg(joint.limits[1]) >= 125.0
    assert spec.handles["lid"].thickness <= 0.012


def test_parameter_ranges_vary() -> None:
    rng = np.random.default_rng(0)
    drawers = [drawer.sample_params(rng) for _ in range(50)]
    laptops = [laptop.sample_params(rng) for _ in range(50)]
    assert {d["handle_shape"] for d in drawers} == {"bar", "round"}
    for key in ("width", "height", "depth", "handle_length", "slot_weight_0", "damping"):
        assert np.ptp([float(d[key]) for d in drawers]) > 0.01
    for key in ("width", "depth", "hinge_inset", "upper_limit", "friction"):
        assert np.ptp([float(d[key]) for d in laptops]) > 0.005


@pytest.mark.parametrize("category", [DRAWER, LAPTOP])
def test_procedural_instances_have_their_categorys_parts(category: CategorySpec) -> None:
    for index in range(5):
        asset = ProceduralAsset(make_instance(category.name, "test", index))
        assert asset.category == category.name and category.layout_problem(asset.part_names) is None
        assert set(asset.child_joints) == set(asset.part_names[1:])
        assert {j.type for j in asset.spec.joints} == {category.joint_type}
