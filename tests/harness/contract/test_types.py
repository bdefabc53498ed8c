"""The data contract: construction validates every number, values are frozen, frames map as
documented, and the dict form round-trips exactly."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.contract import ArticulationEstimate, ContractError, Goal, Joint, Observation, Part, RobotState
from harness.contract.geometry import invert_pose, make_pose

pytestmark = pytest.mark.unit


def _estimate() -> ArticulationEstimate:
    r = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    return ArticulationEstimate(
        "laptop",
        (Part("base", make_pose(r, [0.1, 0.2, 0.3]), [0.1, 0.15, 0.01]), Part("lid", np.eye(4), [0.1, 0.15, 0.004])),
        (Joint("base", "lid", "revolute", [0.0, -1.0, 0.0], [0.0, 0.0, 0.01], 0.5, [0.0, 2.3]),),
        {"latency_s": 0.01, "hypotheses": [1, 2]},
    )


def _observation(**changes: object) -> Observation:
    k = np.array([[200.0, 0, 160], [0, 200, 120], [0, 0, 1]])
    fields: dict[str, object] = dict(
        depth=np.ones((4, 4), np.float32),
        mask=np.zeros((4, 4), bool),
        intrinsics=k,
        extrinsics=np.eye(4),
        category="drawer",
        goal=Goal("drawer_0", 0.15),
        points=np.zeros((0, 3)),
    )
    fields.update(changes)
    return Observation(**fields)  # type: ignore[arg-type]


def test_round_trip_and_transform() -> None:
    est = _estimate()
    again = ArticulationEstimate.from_dict(est.to_dict())
    np.testing.assert_array_equal(again.parts[0].pose, est.parts[0].pose)
    t = make_pose(Rotation.from_euler("z", 0.7).as_matrix(), [1.0, 0.0, 0.0])
    moved = est.transformed(t).transformed(invert_pose(t))
    np.testing.assert_allclose(moved.parts[0].pose, est.parts[0].pose, atol=1e-12)
    np.testing.assert_allclose(moved.joints[0].pivot, est.joints[0].pivot, atol=1e-12)
    assert est.part("lid").name == "lid" and est.joint_of("lid").type == "revolute"


def test_dict_form_is_json_and_exact() -> None:
    est = _estimate()
    d = json.loads(json.dumps(est.to_dict()))
    again = ArticulationEstimate.from_dict(d)
    assert again.to_dict() == est.to_dict()
    for a, b in zip(again.parts, est.parts, strict=True):
        assert a.name == b.name
        np.testing.assert_array_equal(a.pose, b.pose)
        np.testing.assert_array_equal(a.extents, b.extents)
    j, k = again.joints[0], est.joints[0]
    assert (j.parent, j.child, j.type, j.state) == (k.parent, k.child, k.type, k.state)
    np.testing.assert_array_equal(j.axis, k.axis)
    np.testing.assert_array_equal(j.limits, k.limits)
    assert again.diagnostics == {"latency_s": 0.01, "hypotheses": [1, 2]}
    # diagnostics are optional in the dict form
    d.pop("diagnostics")
    assert ArticulationEstimate.from_dict(d).diagnostics == {}


def test_from_dict_names_a_missing_key() -> None:
    d = _estimate().to_dict()
    del d["joints"][0]["pivot"]
    with pytest.raises(ContractError, match="lacks key 'pivot'"):
        ArticulationEstimate.from_dict(d)
    with pytest.raises(ContractError, match="lacks key 'category'"):
        ArticulationEstimate.from_dict({"parts": [], "joints": []})


def test_transform_maps_poses_axes_and_pivots() -> None:
    est = _estimate()
    r = Rotation.from_euler("xyz", [0.4, 0.5, -0.6]).as_matrix()
    t = make_pose(r, [0.5, -1.0, 2.0])
    moved = est.transformed(t)
    np.testing.assert_allclose(moved.parts[0].pose, t @ est.parts[0].pose, atol=1e-12)
    np.testing.assert_array_equal(moved.parts[0].extents, est.parts[0].extents)
    np.testing.assert_allclose(moved.joints[0].axis, r @ est.joints[0].axis, atol=1e-12)  # a direction: no translation
    np.testing.assert_allclose(moved.joints[0].pivot, r @ est.joints[0].pivot + [0.5, -1.0, 2.0], atol=1e-12)
    assert moved.joints[0].state == est.joints[0].state and moved.category == "laptop"
    assert moved.diagnostics == est.diagnostics
    with pytest.raises(ContractError, match="transform"):
        est.transformed(np.diag([2.0, 1.0, 1.0, 1.0]))


def test_values_are_frozen() -> None:
    est = _estimate()
    with pytest.raises(ValueError, match="read-only"):
        est.parts[0].pose[0, 3] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        est.joints[0].axis[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.parts[0].name = "x"  # type: ignore[misc]
    # the constructor copies: changing the caller's array changes nothing
    pose = np.eye(4)
    part = Part("p", pose, [1, 1, 1])
    pose[0, 3] = 9.0
    assert part.pose[0, 3] == 0.0
    assert isinstance(est.parts, tuple) and isinstance(est.joints, tuple)
    assert isinstance(ArticulationEstimate("x", [Part("a", np.eye(4), [1, 1, 1])], []).parts, tuple)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Part("p", np.full((4, 4), np.nan), [1, 1, 1]), "NaN"),
        (lambda: Part("p", np.diag([2.0, 1, 1, 1]), [1, 1, 1]), "orthonormal"),
        (lambda: Part("p", np.diag([1.0, 1, -1, 1]), [1, 1, 1]), "det"),  # a reflection
        (lambda: Part("p", np.eye(4), [1, 0, 1]), "> 0"),
        (lambda: Part("p", np.eye(4), [1, -1, 1]), "> 0"),
        (lambda: Part("p", np.eye(3), [1, 1, 1]), r"shape \(4, 4\)"),
        (lambda: Part("p", np.eye(4), [1, 1]), r"shape \(3,\)"),
        (lambda: Part("p", "not a pose", [1, 1, 1]), "not numeric"),
        (lambda: Part("p", np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), [1, 1, 1]), "last row"),
        (lambda: Part("", np.eye(4), [1, 1, 1]), "non-empty"),
        (lambda: Part("p", np.eye(4), [1, np.inf, 1]), "infinity"),
        (lambda: Joint("a", "b", "revolute", [0, 0, 2], [0, 0, 0], 0, [0, 1]), "unit"),
        (lambda: Joint("a", "b", "screw", [0, 0, 1], [0, 0, 0], 0, [0, 1]), "revolute"),
        (lambda: Joint("a", "b", "prismatic", [0, 0, 1], [0, 0, 0], 0, [1, 0]), "ordered"),
        (lambda: Joint("a", "b", "prismatic", [0, 0, 1], [0, 0, np.nan], 0, [0, 1]), "pivot"),
        (lambda: Joint("a", "b", "prismatic", [0, 0, 1], [0, 0, 0], np.nan, [0, 1]), "state"),
        (lambda: Joint("a", "b", "prismatic", [0, 0, 1], [0, 0, 0], 0, [0, 1, 2]), "limits"),
        (
            lambda: ArticulationEstimate(
                "x",
                (Part("a", np.eye(4), [1, 1, 1]),),
                (Joint("a", "zz", "prismatic", [1, 0, 0], [0, 0, 0], 0, [0, 1]),),
            ),
            "unknown part",
        ),
        (lambda: ArticulationEstimate("x", (), ()), "at least one part"),
        (
            lambda: ArticulationEstimate("x", (Part("a", np.eye(4), [1, 1, 1]), Part("a", np.eye(4), [1, 1, 1])), ()),
            "duplicate part names",
        ),
        (
            lambda: ArticulationEstimate(
                "x",
                (Part("a", np.eye(4), [1, 1, 1]), Part("b", np.eye(4), [1, 1, 1])),
                (Joint("b", "a", "prismatic", [1, 0, 0], [0, 0, 0], 0, [0, 1]),),
            ),
            "root part 'a' cannot be a joint child",
        ),
        (lambda: ArticulationEstimate("x", ({"name": "a"},), ()), "parts must be Part"),  # type: ignore[arg-type]
        (lambda: ArticulationEstimate("x", (Part("a", np.eye(4), [1, 1, 1]),), ("j",)), "joints must be Joint"),  # type: ignore[arg-type]
        (lambda: Goal("", 0.1), "non-empty"),
        (lambda: Goal("lid", np.inf), "goal amount"),
    ],
)
def test_invalid_values_raise_clear_errors(make, message: str) -> None:
    with pytest.raises(ContractError, match=message):
        make()


def test_tolerances_of_the_checks() -> None:
    r = Rotation.from_euler("z", 0.3).as_matrix()
    Part("p", make_pose(r * (1 + 1e-4)), [1, 1, 1])  # float32 round-off of a pose is accepted
    with pytest.raises(ContractError, match="orthonormal"):
        Part("p", make_pose(r * (1 + 1e-2)), [1, 1, 1])
    Joint("a", "b", "revolute", [0, 0, 1 + 5e-5], [0, 0, 0], 0, [0, 1])
    with pytest.raises(ContractError, match="unit"):
        Joint("a", "b", "revolute", [0, 0, 1 + 5e-4], [0, 0, 0], 0, [0, 1])
    Joint("a", "b", "prismatic", [1, 0, 0], [0, 0, 0], 0.2, [0.2, 0.2])  # equal limits are ordered
    assert Goal("lid", 1).amount == 1.0 and isinstance(Goal("lid", 1).amount, float)


def test_lookups_name_the_valid_choices() -> None:
    est = _estimate()
    with pytest.raises(ContractError, match=r"no part 'door'; parts are \['base', 'lid'\]"):
        est.part("door")
    with pytest.raises(ContractError, match=r"no joint moves part 'base'; children are \['lid'\]"):
        est.joint_of("base")
    assert est.joint_of("lid").parent == "base"
    assert isinstance(est.joints[0].state, float)


def test_observation_validation() -> None:
    obs = _observation()
    np.testing.assert_array_equal(obs.camera_to_world, np.eye(4))
    with pytest.raises(ContractError, match="NaN"):
        _observation(depth=np.full((4, 4), np.nan, np.float32))
    with pytest.raises(ContractError, match="non-empty"):
        _observation(depth=np.zeros((0, 0), np.float32))
    with pytest.raises(ContractError, match="non-empty"):
        _observation(depth=np.ones(4, np.float32))
    with pytest.raises(ContractError, match="mask must be bool"):
        _observation(mask=np.zeros((4, 4), np.uint8))
    with pytest.raises(ContractError, match="mask must be bool"):
        _observation(mask=np.zeros((4, 5), bool))
    with pytest.raises(ContractError, match="intrinsics"):
        _observation(intrinsics=np.eye(4))
    with pytest.raises(ContractError, match="extrinsics"):
        _observation(extrinsics=np.diag([1.0, 1.0, 2.0, 1.0]))
    with pytest.raises(ContractError, match=r"points must be \(N, 3\)"):
        _observation(points=np.zeros((5, 2)))


def test_camera_to_world_inverts_the_extrinsics() -> None:
    world_to_cam = make_pose(Rotation.from_euler("xyz", [0.3, -1.0, 2.0]).as_matrix(), [0.2, 0.1, 1.5])
    obs = _observation(extrinsics=world_to_cam)
    np.testing.assert_allclose(obs.camera_to_world @ world_to_cam, np.eye(4), atol=1e-12)
    point_cam = world_to_cam @ np.array([0.3, 0.4, 0.5, 1.0])
    np.testing.assert_allclose(obs.camera_to_world @ point_cam, [0.3, 0.4, 0.5, 1.0], atol=1e-12)


def test_robot_state() -> None:
    q = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.01, 0.02])
    s = RobotState(q, [0.4, 0.0, 0.3], np.eye(4))
    np.testing.assert_array_equal(s.arm, q[:7])
    assert s.finger_gap == float(np.float32(0.01) + np.float32(0.02))
    assert isinstance(s.finger_gap, float)
    with pytest.raises(ContractError, match=r"qpos: expected shape \(9,\)"):
        RobotState(q[:7], [0, 0, 0], np.eye(4))
    with pytest.raises(ContractError, match="tcp"):
        RobotState(q, [0, 0, np.nan], np.eye(4))
    with pytest.raises(ContractError, match="base_pose"):
        RobotState(q, [0, 0, 0], np.zeros((4, 4)))


def test_world_points_back_project_every_masked_pixel_by_hand() -> None:
    k = np.array([[2.0, 0, 1.5], [0, 4.0, 1.5], [0, 0, 1]])
    depth = np.zeros((4, 4), np.float32)
    depth[1, 3], depth[2, 0], depth[3, 3] = 2.0, 1.0, 5.0
    mask = np.zeros((4, 4), bool)
    mask[1, 3] = mask[2, 0] = mask[0, 0] = True  # (0, 0) has no depth; (3, 3) is not masked
    camera_in_world = make_pose(Rotation.from_euler("z", 90, degrees=True).as_matrix(), [1.0, 2.0, 3.0])
    obs = _observation(depth=depth, mask=mask, intrinsics=k, extrinsics=invert_pose(camera_in_world))
    # pixel (u=3, v=1) at 2 m: x = (3 - 1.5) 2 / 2 = 1.5, y = (1 - 1.5) 2 / 4 = -0.25; (u=0, v=2) at 1 m
    cam = np.array([[1.5, -0.25, 2.0], [-0.75, 0.125, 1.0]])  # row-major order
    want = cam @ camera_in_world[:3, :3].T + camera_in_world[:3, 3]
    np.testing.assert_allclose(obs.world_points(), want, atol=1e-12)


def test_leveled_turns_the_root_upright_and_keeps_positions() -> None:
    # a laptop tilted 7 deg about a horizontal axis, yawed 0.6 rad, lid open 1 rad about the hinge
    yaw = Rotation.from_euler("z", 0.6).as_matrix()
    tilt = Rotation.from_rotvec(np.radians(7.0) * np.array([0.6, 0.8, 0.0])).as_matrix()
    hinge = Rotation.from_rotvec([0.0, -1.0, 0.0]).as_matrix()
    base, lid = tilt @ yaw, tilt @ yaw @ hinge
    est = ArticulationEstimate(
        "laptop",
        (
            Part("base", make_pose(base, [0.1, 0.2, 0.3]), [0.1, 0.15, 0.01]),
            Part("lid", make_pose(lid, [0.0, 0.2, 0.4]), [0.1, 0.15, 0.004]),
        ),
        (Joint("base", "lid", "revolute", tilt @ yaw @ [0.0, -1.0, 0.0], [0.05, 0.2, 0.31], 1.0, [0.0, 2.3]),),
        {"latency_s": 0.01},
    )
    up = np.array([0.0, 0.0, 1.0])
    level = est.leveled(up)
    # independent: the untilted poses, built without the tilt
    np.testing.assert_allclose(level.parts[0].pose[:3, :3], yaw, atol=1e-12)
    np.testing.assert_allclose(level.parts[1].pose[:3, :3], yaw @ hinge, atol=1e-12)
    np.testing.assert_allclose(level.joints[0].axis, yaw @ [0.0, -1.0, 0.0], atol=1e-12)
    for a, b in zip(level.parts, est.parts, strict=True):  # positions, extents and pivots stay
        np.testing.assert_array_equal(a.pose[:3, 3], b.pose[:3, 3])
        np.testing.assert_array_equal(a.extents, b.extents)
    np.testing.assert_array_equal(level.joints[0].pivot, est.joints[0].pivot)
    assert level.joints[0].state == 1.0
    assert level.diagnostics["leveled_deg"] == pytest.approx(7.0, abs=1e-9)
    assert level.diagnostics["latency_s"] == 0.01
    # in any frame: the camera's up, and an upright estimate is left as it is
    cam = Rotation.from_euler("xyz", [2.0, 0.3, -1.0]).as_matrix()
    in_cam = est.transformed(make_pose(cam, [0.0, 0.0, 1.0])).leveled(cam @ up)
    np.testing.assert_allclose(in_cam.parts[0].pose[:3, :3], cam @ yaw, atol=1e-12)
    again = level.leveled(up)
    np.testing.assert_allclose(again.parts[1].pose, level.parts[1].pose, atol=1e-12)
    assert again.diagnostics["leveled_deg"] == pytest.approx(0.0, abs=1e-6)


def test_leveled_rights_an_upside_down_root() -> None:
    flipped = Rotation.from_euler("x", np.pi).as_matrix()
    est = ArticulationEstimate("drawer", (Part("body", make_pose(flipped), [0.2, 0.3, 0.3]),), ())
    level = est.leveled(np.array([0.0, 0.0, 2.0]))  # any length
    np.testing.assert_allclose(level.parts[0].pose[:3, 2], [0.0, 0.0, 1.0], atol=1e-12)
    assert level.diagnostics["leveled_deg"] == pytest.approx(180.0)


def test_up_is_the_world_z_in_the_camera_frame() -> None:
    world_to_cam = make_pose(Rotation.from_euler("xyz", [0.3, -1.0, 2.0]).as_matrix(), [0.2, 0.1, 1.5])
    obs = _observation(extrinsics=world_to_cam)
    # two camera-frame points, one above the other in the world
    low = world_to_cam @ [0.4, 0.1, 0.2, 1.0]
    high = world_to_cam @ [0.4, 0.1, 0.7, 1.0]
    np.testing.assert_allclose(obs.up, (high - low)[:3] / 0.5, atol=1e-12)
