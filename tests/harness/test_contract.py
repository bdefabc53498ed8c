import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.contract import ArticulationEstimate, ContractError, Goal, Joint, Observation, Part
from harness.geometry import invert_pose, make_pose, matrix_to_quat_wxyz, quat_wxyz_to_matrix, wxyz_to_xyzw


def _estimate() -> ArticulationEstimate:
    r = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    return ArticulationEstimate(
        "laptop",
        (Part("base", make_pose(r, [0.1, 0.2, 0.3]), [0.1, 0.15, 0.01]), Part("lid", np.eye(4), [0.1, 0.15, 0.004])),
        (Joint("base", "lid", "revolute", [0.0, -1.0, 0.0], [0.0, 0.0, 0.01], 0.5, [0.0, 2.3]),),
    )


def test_quaternion_conventions_match_scipy() -> None:
    rng = np.random.default_rng(0)
    for q in Rotation.random(20, random_state=1).as_quat():  # xyzw
        wxyz = np.r_[q[3], q[:3]]
        np.testing.assert_allclose(quat_wxyz_to_matrix(wxyz), Rotation.from_quat(q).as_matrix(), atol=1e-12)
        back = matrix_to_quat_wxyz(quat_wxyz_to_matrix(wxyz))
        assert min(np.abs(back - wxyz).max(), np.abs(back + wxyz).max()) < 1e-9
        np.testing.assert_allclose(np.abs(wxyz_to_xyzw(back)), np.abs(q), atol=1e-9)
    t = make_pose(Rotation.random(random_state=2).as_matrix(), rng.normal(size=3))
    np.testing.assert_allclose(t @ invert_pose(t), np.eye(4), atol=1e-12)


def test_round_trip_and_transform() -> None:
    est = _estimate()
    again = ArticulationEstimate.from_dict(est.to_dict())
    np.testing.assert_array_equal(again.parts[0].pose, est.parts[0].pose)
    t = make_pose(Rotation.from_euler("z", 0.7).as_matrix(), [1.0, 0.0, 0.0])
    moved = est.transformed(t).transformed(invert_pose(t))
    np.testing.assert_allclose(moved.parts[0].pose, est.parts[0].pose, atol=1e-12)
    np.testing.assert_allclose(moved.joints[0].pivot, est.joints[0].pivot, atol=1e-12)
    assert est.part("lid").name == "lid" and est.joint_of("lid").type == "revolute"


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Part("p", np.full((4, 4), np.nan), [1, 1, 1]), "NaN"),
        (lambda: Part("p", np.diag([2.0, 1, 1, 1]), [1, 1, 1]), "orthonormal"),
        (lambda: Part("p", np.eye(4), [1, 0, 1]), "> 0"),
        (lambda: Joint("a", "b", "revolute", [0, 0, 2], [0, 0, 0], 0, [0, 1]), "unit"),
        (lambda: Joint("a", "b", "screw", [0, 0, 1], [0, 0, 0], 0, [0, 1]), "revolute"),
        (lambda: Joint("a", "b", "prismatic", [0, 0, 1], [0, 0, 0], 0, [1, 0]), "ordered"),
        (
            lambda: ArticulationEstimate(
                "x",
                (Part("a", np.eye(4), [1, 1, 1]),),
                (Joint("a", "zz", "prismatic", [1, 0, 0], [0, 0, 0], 0, [0, 1]),),
            ),
            "unknown part",
        ),
        (lambda: ArticulationEstimate("x", (), ()), "at least one part"),
    ],
)
def test_invalid_values_raise_clear_errors(make, message: str) -> None:
    with pytest.raises(ContractError, match=message):
        make()


def test_observation_rejects_bad_depth() -> None:
    k = np.array([[200.0, 0, 160], [0, 200, 120], [0, 0, 1]])
    good = dict(
        mask=np.zeros((4, 4), bool),
        intrinsics=k,
        extrinsics=np.eye(4),
        category="drawer",
        goal=Goal("drawer_0", 0.15),
        points=np.zeros((0, 3)),
    )
    Observation(depth=np.ones((4, 4), np.float32), **good)
    with pytest.raises(ContractError, match="NaN"):
        Observation(depth=np.full((4, 4), np.nan, np.float32), **good)
    with pytest.raises(ContractError, match="non-empty"):
        Observation(depth=np.zeros((0, 0), np.float32), **good)
