"""Placing an object so that its target part, not its centre, stands where the task drew it."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract.geometry import make_pose, rot_z
from tasks.assets.asset import ProceduralAsset
from tasks.assets.splits import make_instance
from tasks.placement import centre_on_part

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
