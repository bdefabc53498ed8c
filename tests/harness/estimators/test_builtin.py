"""The built-in estimators: exact injected errors, privilege by class identity, a valid floor."""

import numpy as np
import pytest

from harness.contract import ArticulationEstimate, EstimatorError, Goal, Joint, Observation, Part
from harness.contract.geometry import make_pose
from harness.estimators import DummyEstimator, NoisyOracleEstimator, OracleEstimator
from harness.eval.factory import is_privileged, make_estimator
from harness.metrics import articulation_errors

pytestmark = pytest.mark.unit

GT = ArticulationEstimate(
    "drawer",
    (
        Part("body", make_pose(None, [0, 0, 1.0]), [0.2, 0.3, 0.25]),
        Part("drawer_0", make_pose(None, [0.1, 0, 1.1]), [0.2, 0.25, 0.05]),
    ),
    (Joint("body", "drawer_0", "prismatic", [1.0, 0, 0], [0.1, 0, 1.1], 0.02, [0, 0.3]),),
)


def _obs() -> Observation:
    k = np.array([[200.0, 0, 32], [0, 200, 24], [0, 0, 1]])
    return Observation(
        np.ones((48, 64), np.float32),
        np.ones((48, 64), bool),
        k,
        np.eye(4),
        "drawer",
        Goal("drawer_0", 0.15),
        np.random.default_rng(0).normal(size=(64, 3)).astype(np.float32),
    )


def test_noisy_oracle_injects_exact_magnitudes_reproducibly() -> None:
    est = make_estimator("noisy-oracle:rot_deg=4,trans_m=0.03,axis_deg=2,state=0.01")
    assert isinstance(est, NoisyOracleEstimator)
    outs = []
    for _ in range(2):
        est.reset(7)
        est.receive_ground_truth(GT)
        outs.append(est.estimate(_obs()))
    assert outs[0].to_dict() == outs[1].to_dict()
    err = articulation_errors(outs[0], GT)
    for p in err.parts.values():
        assert p.rotation_error_deg == pytest.approx(4.0, abs=1e-6)
        assert p.translation_error_m == pytest.approx(0.03, abs=1e-9)
    assert err.joints["drawer_0"].axis_angle_error_deg == pytest.approx(2.0, abs=1e-6)
    assert err.joints["drawer_0"].state_error == pytest.approx(0.01)
    est.reset(8)
    est.receive_ground_truth(GT)
    assert est.estimate(_obs()).to_dict() != outs[0].to_dict()
    for bad in (-1, float("nan"), True, "3"):
        with pytest.raises(EstimatorError, match=">= 0"):
            NoisyOracleEstimator(rot_deg=bad)


def test_only_privileged_estimators_can_receive_ground_truth() -> None:
    assert is_privileged(OracleEstimator()) and is_privileged(NoisyOracleEstimator())
    assert not is_privileged(DummyEstimator())

    class PosingAsTheOracle(OracleEstimator):
        privileged = True

    PosingAsTheOracle.__module__ = OracleEstimator.__module__
    assert not is_privileged(PosingAsTheOracle())  # by class identity, not by name or flag
    with pytest.raises(EstimatorError, match="not privileged"):
        DummyEstimator().receive_ground_truth(GT)
    with pytest.raises(EstimatorError, match="no ground truth"):
        OracleEstimator().estimate(_obs())
    # an Observation carries arrays and a goal, nothing that leads back to the simulator
    obs = _obs()
    fields = {k: type(v).__name__ for k, v in vars(obs).items()}
    assert set(fields) == {"depth", "mask", "intrinsics", "extrinsics", "category", "goal", "points"}
    assert all(t in ("ndarray", "str", "Goal") for t in fields.values())


def test_dummy_is_valid_and_uninformed() -> None:
    est = DummyEstimator().estimate(_obs())
    assert [p.name for p in est.parts] == [
        "body",
        "drawer_0",
        "drawer_1",
        "drawer_2",
        "drawer_3",
    ]  # the most a drawer has
    assert [j.type for j in est.joints] == ["prismatic"] * 4
    np.testing.assert_allclose(est.parts[0].pose[:3, 3], _obs().points.mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(est.parts[0].pose[:3, :3], np.eye(3))
    obs = _obs()
    laptop = Observation(obs.depth, obs.mask, obs.intrinsics, obs.extrinsics, "laptop", Goal("lid", 1.9), obs.points)
    assert [p.name for p in DummyEstimator().estimate(laptop).parts] == ["base", "lid"]
    unknown = Observation(obs.depth, obs.mask, obs.intrinsics, obs.extrinsics, "toaster", obs.goal, obs.points)
    with pytest.raises(EstimatorError, match="unknown category 'toaster'"):
        DummyEstimator().estimate(unknown)
