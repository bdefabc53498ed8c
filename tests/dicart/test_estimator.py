"""The estimator: the shipped checkpoints' reference estimates, the translation of model outputs
into an estimate (hand-made cases), hypotheses on SO(3), options and errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dicart.errors import DICArtError, DICArtEstimatorError
from dicart.estimator import DICArtEstimator, to_estimate
from harness.contract import EstimatorError, Goal, Observation
from harness.contract.geometry import axis_angle_matrix
from harness.contract.geometry import chordal_mean as mean_rotation
from harness.eval.factory import make_estimator
from tasks.kits import DRAWER, LAPTOP
from tests.dicart.conftest import FIXTURES
from tests.reproducibility import differences, reference_tolerance

pytestmark = pytest.mark.unit

GOALS = {"drawer": Goal("drawer_0", 0.15), "laptop": Goal("lid", 1.9)}


def _obs(category: str, points: np.ndarray, extrinsics: np.ndarray | None = None) -> Observation:
    e = np.eye(4) if extrinsics is None else extrinsics
    return Observation(
        np.ones((4, 4), np.float32), np.ones((4, 4), bool), np.eye(3), e, category, GOALS[category], points
    )


@pytest.mark.usefixtures("one_thread")
@pytest.mark.parametrize("category", ["laptop", "drawer"])
def test_the_shipped_checkpoints_give_the_reference_estimates(category: str) -> None:
    """Same checkpoint, cloud, camera and seed: the same estimate to the last bit, for the default
    options and the ablations (see ``fixtures/README.md``; ``regenerate_estimates.py`` wrote them)."""
    tolerance = reference_tolerance()
    reference = json.loads((FIXTURES / "estimates_reference.json").read_text())
    with np.load(FIXTURES / "observations.npz") as z:
        points, extrinsics = z[category], z[f"{category}/extrinsics"]
    for key, want in reference.items():
        cat, options = key.split("|")
        if cat != category:
            continue
        est = DICArtEstimator(**json.loads(options))
        est.reset(0)
        got = est.estimate(_obs(category, points, extrinsics)).to_dict()
        got.pop("diagnostics")
        problems = differences(got, want, key, tolerance)
        assert not problems, f"{key}: the estimate changed: " + "; ".join(problems[:10])


def _rot(seed: int) -> np.ndarray:
    return Rotation.random(random_state=seed).as_matrix()


def _drawer_heads(h: int = 1) -> dict[str, np.ndarray]:
    """Hand-made kinematic heads of a drawer (3 joints), the same for ``h`` hypotheses."""
    heads = {
        "axis": np.array([[1.0, 0.0, 0.0]] * 3),  # +x of the body, in its frame
        "pivot": np.array([[0.1, 0.0, 0.2], [0.1, 0.0, 0.0], [0.1, 0.0, -0.2]]),
        "motion": np.array([[1.0, 0.0, 0.0]] * 3),
        "rest_dir": np.array([[1.0, 0.0, 0.0]] * 3),
        "rest_offset": np.array([[0.01, 0.0, 0.2], [0.01, 0.0, 0.0], [0.01, 0.0, -0.2]]),
        "slide": np.array([0.12, 0.0, 0.3]),
        "extents": np.array([[0.2, 0.25, 0.3], [0.19, 0.22, 0.09], [0.19, 0.22, 0.09], [0.19, 0.22, 0.09]]),
    }
    return {k: np.repeat(v[None], h, axis=0) for k, v in heads.items()}


def test_prismatic_coupling_and_coupling_off_give_the_documented_child_poses() -> None:
    r_body = _rot(1)
    rot = np.stack([r_body, _rot(2), _rot(3), _rot(4)])[None]  # (1, 4, 3, 3): children off by a lot
    trans = np.array([[[0.0, 0.0, 0.05], [0.1, 0.0, 0.2], [0.1, 0.0, 0.0], [0.1, 0.0, -0.2]]])
    centroid = np.array([0.2, -0.1, 1.1])
    kin = _drawer_heads()
    t_body = centroid + trans[0, 0]
    parts, joints = to_estimate(DRAWER, rot, trans, kin, centroid, "parent", "on")
    assert [p.name for p in parts] == list(DRAWER.layout(3))
    np.testing.assert_allclose(parts[0].pose[:3, :3], r_body, atol=1e-12)
    np.testing.assert_allclose(parts[0].pose[:3, 3], t_body, atol=1e-12)
    for j, (part, joint) in enumerate(zip(parts[1:], joints, strict=True)):
        d, u_body, r = kin["slide"][0, j], kin["axis"][0, j], kin["rest_offset"][0, j]
        # the body's rotation; its centre moved by R_body (d u + rest_offset)
        np.testing.assert_allclose(part.pose[:3, :3], r_body, atol=1e-12)
        np.testing.assert_allclose(part.pose[:3, 3], t_body + r_body @ (d * u_body + r), atol=1e-12)
        np.testing.assert_allclose(part.extents, kin["extents"][0, j + 1])
        assert (joint.parent, joint.child, joint.type) == ("body", DRAWER.parts[j + 1], "prismatic")
        np.testing.assert_allclose(joint.axis, r_body @ u_body, atol=1e-12)  # to the camera frame
        np.testing.assert_allclose(joint.pivot, kin["pivot"][0, j] + centroid, atol=1e-12)
        assert joint.state == pytest.approx(d) and tuple(joint.limits) == DRAWER.joint_limits
    off, joints_off = to_estimate(DRAWER, rot, trans, kin, centroid, "parent", "off")
    for p in range(4):  # every part its own diffused pose
        np.testing.assert_allclose(off[p].pose[:3, :3], rot[0, p], atol=1e-12)
        np.testing.assert_allclose(off[p].pose[:3, 3], trans[0, p] + centroid, atol=1e-12)
    for a, b in zip(joints, joints_off, strict=True):  # the joints do not depend on coupling
        np.testing.assert_allclose(a.axis, b.axis)
        assert a.state == b.state
    _, camera = to_estimate(DRAWER, rot, trans, kin, centroid, "camera", "on")
    np.testing.assert_allclose(camera[0].axis, [1.0, 0.0, 0.0])  # older checkpoints: camera-frame axes


def test_a_revolute_state_is_the_signed_angle_of_the_motion_axis_from_its_rest_direction() -> None:
    r_base = _rot(5)
    u_base = np.array([0.0, -1.0, 0.0])
    rest_dir = np.array([1.0, 0.0, 0.0])
    for theta in (0.4, 1.9, -0.3):
        b = r_base @ axis_angle_matrix(u_base, theta) @ rest_dir + 0.3 * (r_base @ u_base)  # off the normal plane
        kin = {
            "axis": u_base[None, None],
            "pivot": np.array([[[-0.15, 0.0, 0.01]]]),
            "motion": b[None, None],
            "rest_dir": rest_dir[None, None],
            "rest_offset": np.array([[[0.0, 0.0, 0.02]]]),
            "slide": np.zeros((1, 1)),
            "extents": np.array([[[0.15, 0.2, 0.01], [0.15, 0.2, 0.005]]]),
        }
        rot = np.stack([r_base, np.eye(3)])[None]
        parts, (joint,) = to_estimate(LAPTOP, rot, np.zeros((1, 2, 3)), kin, np.zeros(3))
        assert joint.state == pytest.approx(theta, abs=1e-12)
        expected = axis_angle_matrix(joint.axis, theta) @ r_base  # the lid: the base turned about the hinge
        np.testing.assert_allclose(parts[1].pose[:3, :3], expected, atol=1e-12)


def test_several_hypotheses_average_on_so3() -> None:
    r0, t0 = _rot(7), np.array([0.05, -0.02, 0.1])
    deltas = [
        Rotation.from_rotvec(v).as_matrix() for v in ([0.2, 0, 0], [-0.2, 0, 0], [0, 0.1, 0.05], [0, -0.1, -0.05])
    ]
    rot = np.stack([np.stack([r0 @ d] * 4) for d in deltas])  # (4, 4, 3, 3): symmetric spreads about r0
    trans = np.stack([np.tile(t0 + off, (4, 1)) for off in np.eye(3)[[0, 0, 1, 2]] * 0.01])
    kin = _drawer_heads(4)
    kin["extents"] = kin["extents"] * np.array([1.0, 1.1, 0.9, 1.0])[:, None, None]
    parts, _ = to_estimate(DRAWER, rot, trans, kin, np.zeros(3), coupling="off")
    for part in parts:
        np.testing.assert_allclose(part.pose[:3, :3], r0, atol=1e-12)  # not the (non-rotation) matrix mean
        np.testing.assert_allclose(part.pose[:3, 3], trans[:, 0].mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(parts[0].extents, _drawer_heads()["extents"][0, 0], rtol=1e-12)


def test_the_mean_rotation_is_the_chordal_l2_minimiser() -> None:
    rng = np.random.default_rng(8)
    for seed in range(5):
        hyp = Rotation.random(6, random_state=seed).as_matrix()
        m = mean_rotation(hyp)
        assert np.linalg.det(m) == pytest.approx(1.0) and np.allclose(m @ m.T, np.eye(3))
        cost = ((hyp - m) ** 2).sum()
        nearby = (Rotation.from_rotvec(rng.normal(0, 0.05, (300, 3))) * Rotation.from_matrix(m)).as_matrix()
        others = np.concatenate([nearby, hyp, Rotation.random(300, random_state=seed + 10).as_matrix()])
        assert all(cost <= ((hyp - r) ** 2).sum() + 1e-9 for r in others)
    r = np.stack([axis_angle_matrix([0, 0, 1], x) for x in (0.1, -0.1)])
    np.testing.assert_allclose(mean_rotation(r), np.eye(3), atol=1e-9)


def test_the_estimator_is_seeded_and_kinematically_consistent(tiny_laptop_model: Path) -> None:
    rng = np.random.default_rng(0)
    obs = _obs("laptop", (rng.normal(size=(128, 3)) * 0.1 + [0, 0, 1]).astype(np.float32))
    est = make_estimator(f"dicart:checkpoint={tiny_laptop_model},steps=5,hypotheses=2")
    assert isinstance(est, DICArtEstimator)
    est.reset(1)
    a = est.estimate(obs)
    est.reset(1)
    assert est.estimate(obs).to_dict()["parts"] == a.to_dict()["parts"]  # seeded
    base, lid, joint = a.parts[0], a.parts[1], a.joints[0]
    # coupling on: the lid is the base rotated about the estimated axis by the estimated state
    np.testing.assert_allclose(
        lid.pose[:3, :3], axis_angle_matrix(joint.axis, joint.state) @ base.pose[:3, :3], atol=1e-6
    )
    assert a.diagnostics["hypotheses"] == 2 and a.diagnostics["latency_s"] > 0
    off = DICArtEstimator(checkpoint=str(tiny_laptop_model), steps=5, coupling="off")
    assert not np.allclose(off.estimate(obs).parts[1].pose, lid.pose)
    assert est.checkpoint_sha256.startswith(f"{tiny_laptop_model.name}=")


def test_a_gravity_frame_model_turns_with_the_camera(tiny_laptop_model: Path) -> None:
    """The model reads the cloud in the world's axes: the same scene seen by a camera turned by R
    (points R p, extrinsics R E) gives the estimate turned by R, to float precision."""
    from harness.contract.geometry import make_pose

    rng = np.random.default_rng(2)
    points = (rng.normal(size=(128, 3)) * 0.1 + [0, 0, 1]).astype(np.float64)
    extrinsics = make_pose(_rot(3), [0.1, -0.2, 0.3])
    turn = _rot(4)
    est = DICArtEstimator(checkpoint=str(tiny_laptop_model), steps=5)
    est.reset(0)
    a = est.estimate(_obs("laptop", points.astype(np.float32), extrinsics))
    est.reset(0)
    b = est.estimate(_obs("laptop", (points @ turn.T).astype(np.float32), make_pose(turn, [0, 0, 0]) @ extrinsics))
    for pa, pb in zip(a.parts, b.parts, strict=True):
        np.testing.assert_allclose(pb.pose[:3, :3], turn @ pa.pose[:3, :3], atol=2e-4)
        np.testing.assert_allclose(pb.pose[:3, 3], turn @ pa.pose[:3, 3], atol=2e-4)
    np.testing.assert_allclose(b.joints[0].axis, turn @ a.joints[0].axis, atol=2e-4)
    assert b.joints[0].state == pytest.approx(a.joints[0].state, abs=1e-3)


def test_flow_refuses_a_checkpoint_whose_decoded_positions_were_never_scored(
    synthetic_laptop: Path, tmp_path: Path
) -> None:
    from dicart.checkpoint import TrainConfig
    from dicart.trainer import train

    old = TrainConfig("laptop", epochs=1, batch=4, val_samples=2, val_reverse_steps=2, score_clean=False)
    path = train(old, synthetic_laptop, synthetic_laptop, tmp_path / "run", log=lambda _: None)
    with pytest.raises(DICArtEstimatorError, match=r"trained without score_clean.*reverse=commit"):
        DICArtEstimator(checkpoint=str(path)).prepare("laptop")
    DICArtEstimator(checkpoint=str(path), reverse="commit").prepare("laptop")  # what it ran before


def test_options_and_inputs_it_cannot_use_are_clear_errors(tiny_laptop_model: Path, tmp_path: Path) -> None:
    for bad, match in (({"reverse": "sideways"}, "reverse must be"), ({"coupling": "maybe"}, "coupling must be")):
        with pytest.raises(DICArtEstimatorError, match=match):
            DICArtEstimator(**bad)  # type: ignore[arg-type]
    with pytest.raises(EstimatorError, match=">= 1"):
        DICArtEstimator(hypotheses=0)
    with pytest.raises(EstimatorError, match=r"steps must be at most .*'s T = \d+ reverse steps, got 100000"):
        DICArtEstimator(checkpoint=str(tiny_laptop_model), steps=100000).prepare("laptop")
    points = np.tile(np.float32([0.0, 0.0, 1.0]), (64, 1))
    with pytest.raises(EstimatorError, match="is a 'laptop' model"):
        DICArtEstimator(checkpoint=str(tiny_laptop_model)).estimate(_obs("drawer", points))
    with pytest.raises(EstimatorError, match="does not exist; train one with `apeloop train --category laptop`"):
        DICArtEstimator(checkpoint=str(tmp_path / "none.pt")).estimate(_obs("laptop", points))
    with pytest.raises(EstimatorError, match="empty point cloud"):
        DICArtEstimator(checkpoint=str(tiny_laptop_model)).estimate(_obs("laptop", np.zeros((0, 3), np.float32)))
    assert issubclass(DICArtEstimatorError, DICArtError) and issubclass(DICArtEstimatorError, EstimatorError)


def test_the_estimator_imports_neither_the_trainer_nor_the_data_generator() -> None:
    code = "import json, sys, dicart.estimator; print(json.dumps([m for m in sys.modules if m.startswith('dicart')]))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = set(json.loads(out))
    assert not loaded & {"dicart.trainer", "dicart.data", "dicart.bench", "dicart.cli"}, loaded


def test_the_estimate_is_leveled_unless_asked_not_to(tiny_laptop_model: Path) -> None:
    from tests.plugin_checks import check_upright, laptop_observation

    check_upright(f"dicart:checkpoint={tiny_laptop_model},steps=5", laptop_observation())
