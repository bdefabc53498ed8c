"""Placing an object so that its target part, not its centre, stands where the task drew it; a box
on the table; the instance an episode draws; the joint-limit check of a physics blow-up (tasks.placement)."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract.geometry import make_pose, rot_z
from tasks.assets.asset import ProceduralAsset
from tasks.assets.splits import SPLIT_SIZE, make_instance
from tasks.placement import beyond_limits, centre_on_part, episode_instance, table_pose

pytestmark = pytest.mark.unit


def test_a_side_drawer_is_brought_to_where_the_centre_was_placed() -> None:
    root = make_pose(rot_z(np.deg2rad(200.0)), [0.3, 0.1, 0.4])
    drawer = make_pose(None, [0.05, -0.17, 0.2])  # in the root frame: to one side, near the top
    moved = centre_on_part(root, drawer)
    part_world = moved @ drawer
    # Across the robot's view (the root's y) the drawer is where the root's centre was; along
    # the root's x and z, and in rotation, nothing else changed.
    offset = root[:3, :3].T @ (part_world[:3, 3] - root[:3, 3])
    np.testing.assert_allclose(offset, [0.05, 0.0, 0.2], atol=1e-12)
    np.testing.assert_array_equal(moved[:3, :3], root[:3, :3])


@pytest.mark.parametrize("category", ["drawer", "laptop"])
def test_procedural_parts_are_centred_so_their_episodes_do_not_move(category: str) -> None:
    root = make_pose(rot_z(0.7), [0.3, 0.1, 0.4])
    for index in range(5):
        asset = ProceduralAsset(make_instance(category, "test", index))
        for part in asset.part_names:
            assert centre_on_part(root, asset.closed_poses[part]) is root


def test_a_box_on_the_table_stands_on_it_turned_by_its_yaw() -> None:
    """The pose of a box standing on the table: its centre ``half_height`` above the table at
    (x, y), turned about the vertical by ``yaw`` and not tilted, so its bottom face lies on the table."""
    pose = table_pose(0.4, -0.2, np.deg2rad(30.0), 0.15)
    np.testing.assert_allclose(pose[:3, 3], [0.4, -0.2, 0.15], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], rot_z(np.deg2rad(30.0)), atol=1e-12)
    np.testing.assert_array_equal(pose[3], [0.0, 0.0, 0.0, 1.0])
    bottom = pose @ np.array([0.1, -0.05, -0.15, 1.0])  # a corner of the bottom face, in the box's frame
    assert bottom[2] == pytest.approx(0.0, abs=1e-12)


def test_a_family_split_draws_from_its_base_split() -> None:
    """``varied/test`` has the size of ``test``: each episode draws the same index from both, in range."""
    for seed in range(20):
        index = episode_instance(seed, "varied/test")
        assert index == episode_instance(seed, "test")
        assert 0 <= index < SPLIT_SIZE["test"]


def test_a_joint_at_its_limits_slack_edge_has_not_left_its_limits() -> None:
    """Past the limits by *more than* the slack is a blow-up: exactly the slack is not, a hair more is,
    on either side."""
    limits = np.array([[0.0, 1.0]])
    assert not beyond_limits([-0.25], limits, at_least=0.25)
    assert not beyond_limits([1.25], limits, at_least=0.25)
    assert beyond_limits([-0.2500001], limits, at_least=0.25)
    assert beyond_limits([1.2500001], limits, at_least=0.25)


def test_the_slack_is_a_share_of_the_range_wherever_the_range_lies() -> None:
    """The slack is ``share`` of the range's width, the same for a range around zero as for one
    starting at zero: 5 % of [-1, 1] is 0.1."""
    limits = np.array([[-1.0, 1.0], [0.0, 2.0]])
    assert not beyond_limits([1.09, 2.09], limits)
    assert not beyond_limits([-1.09, -0.09], limits)
    assert beyond_limits([1.11, 1.0], limits)
    assert beyond_limits([-1.11, 1.0], limits)
