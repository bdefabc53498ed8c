"""The door category: procedural appliances, the success rule and the importer's door rules."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract.geometry import axis_angle_matrix, transform_points
from tasks.assets.common import bounds_half_extents
from tasks.assets.splits import make_instance
from tasks.kits import DOOR
from tasks.success import door_rule

pytestmark = pytest.mark.unit


def test_the_kit_names_the_door_task_its_parts_and_its_code() -> None:
    assert (DOOR.task_id, DOOR.parts, DOOR.joint_type) == ("OpenDoor-v1", ("body", "door"), "revolute")
    assert DOOR.success_amount == pytest.approx(np.deg2rad(60.0))
    assert DOOR.load("strategy").__name__ == "swing_door" and DOOR.load("success") is door_rule
    assert DOOR.generator("")[0] == 3 and DOOR.load("importer").model_cats[0] == "Microwave"


def test_every_kind_and_hinge_is_drawn_and_instances_are_pure_functions_of_their_seed() -> None:
    specs = [make_instance("door", "train", i) for i in range(120)]
    assert {(s.params["kind"], s.params["hinge"]) for s in specs} == {
        ("microwave", "left"),
        ("microwave", "right"),
        ("safe", "left"),
        ("safe", "right"),
        ("oven", "bottom"),
        ("dishwasher", "bottom"),
    }
    assert {s.params["handle_shape"] for s in specs} == {"bar", "knob"}
    assert make_instance("door", "test", 5).params == make_instance("door", "test", 5).params


def _edge_motion(index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(handle centre in the body frame closed, and turned by +10 degrees, the body's x)."""
    spec = make_instance("door", "val", index)
    joint = spec.joints[0]
    door_in_body = joint.pose_in_parent @ np.linalg.inv(joint.pose_in_child)
    handle = transform_points(door_in_body, spec.handles["door"].center[None])[0]
    pivot, axis = joint.pose_in_parent[:3, 3], joint.pose_in_parent[:3, 0]
    turned = pivot + axis_angle_matrix(axis, np.deg2rad(10.0)) @ (handle - pivot)
    return handle, turned, spec.link("body").extents


@pytest.mark.parametrize("index", range(16))
def test_a_positive_angle_swings_the_handle_out_of_the_front_and_the_closed_door_clears_the_body(index: int) -> None:
    spec = make_instance("door", "val", index)
    joint = spec.joints[0]
    np.testing.assert_allclose(joint.pose_in_parent[:3, :3], joint.pose_in_child[:3, :3])  # closed: same axes
    handle, turned, body_half = _edge_motion(index)
    assert turned[0] > handle[0] + 0.01  # out of the front, towards the robot
    door = spec.link("door")
    centre, half = bounds_half_extents(door.geoms)
    np.testing.assert_allclose(centre, 0.0, atol=1e-9)  # the part frame is its amodal box's centre
    np.testing.assert_allclose(half, door.extents, atol=1e-9)  # which holds panel and handle
    door_centre = (joint.pose_in_parent @ np.linalg.inv(joint.pose_in_child))[:3, 3]
    assert door_centre[0] - door.extents[0] > body_half[0]  # in front of the body, not in it
    assert door_centre[2] - door.extents[2] > -body_half[2] + 0.02  # clear of the table it stands on
    if spec.params["hinge"] == "bottom":
        assert abs(joint.pose_in_parent[2, 0]) < 1e-9 and turned[2] < handle[2]  # a door that comes down
    else:
        assert abs(abs(joint.pose_in_parent[2, 0]) - 1.0) < 1e-9  # upright hinge


def test_the_door_rule_counts_the_angle_from_closed_and_never_a_blow_up() -> None:
    amount = np.deg2rad(60.0)
    assert door_rule([amount], [0.1], 0, amount, False, {}) == (True, {"door_angle": amount})
    assert not door_rule([amount - 1e-3], [0.0], 0, amount, False, {})[0]
    assert not door_rule([2 * amount], [0.0], 0, amount, True, {})[0]
