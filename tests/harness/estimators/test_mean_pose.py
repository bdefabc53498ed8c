"""The mean-pose floor: its statistics against an independent computation, its estimate, its errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.contract import CATEGORIES, EstimatorError, Goal, Observation
from harness.contract.geometry import make_pose
from harness.estimators.mean_pose import MeanPoseEstimator, fit
from harness.eval.factory import make_estimator

pytestmark = pytest.mark.unit


def _samples(n: int = 40, seed: int = 0) -> dict[str, np.ndarray]:
    """Laptop-shaped samples: 2 parts, 1 joint, rotations spread by 20 degrees around one."""
    rng = np.random.default_rng(seed)
    base = Rotation.from_euler("xyz", [100, 10, 30], degrees=True)
    rots = (Rotation.from_rotvec(rng.normal(0, 0.2, (n, 2, 3)).reshape(-1, 3)) * base).as_matrix().reshape(n, 2, 3, 3)
    trans = rng.normal([0.0, 0.1, 1.0], 0.05, (n, 2, 3))
    poses = np.tile(np.eye(4), (n, 2, 1, 1))
    poses[:, :, :3, :3], poses[:, :, :3, 3] = rots, trans
    points = rng.normal(0.0, 0.05, (n, 64, 3)) + trans[:, :1]
    return {
        "points": points,
        "poses": poses,
        "extents": rng.uniform(0.05, 0.2, (n, 2, 3)),
        "axes": np.tile([[0.0, 1.0, 0.0]], (n, 1, 1)) + rng.normal(0, 0.05, (n, 1, 3)),
        "pivots": trans[:, :1] + rng.normal(0, 0.01, (n, 1, 3)),
        "states": rng.uniform(0.5, 1.2, (n, 1)),
    }


def test_the_statistics_are_the_means_of_the_samples() -> None:
    d = _samples()
    stats = fit("laptop", d["points"], d["poses"], d["extents"], d["axes"], d["pivots"], d["states"])
    assert stats["category"] == "laptop" and stats["samples"] == 40
    centroid = d["points"].mean(axis=1)
    for p, part in enumerate(stats["parts"]):
        # scipy's rotation mean is the chordal L2 mean too (computed on quaternions)
        want = Rotation.from_matrix(d["poses"][:, p, :3, :3]).mean().as_matrix()
        np.testing.assert_allclose(part["rotation"], want, atol=1e-9)
        np.testing.assert_allclose(part["offset"], (d["poses"][:, p, :3, 3] - centroid).mean(0), atol=1e-12)
        np.testing.assert_allclose(part["extents"], d["extents"][:, p].mean(0), atol=1e-12)
    unit = d["axes"][:, 0] / np.linalg.norm(d["axes"][:, 0], axis=1, keepdims=True)
    mean_axis = unit.sum(0) / np.linalg.norm(unit.sum(0))
    np.testing.assert_allclose(stats["joints"][0]["axis"], mean_axis, atol=1e-12)
    np.testing.assert_allclose(stats["joints"][0]["pivot_offset"], (d["pivots"][:, 0] - centroid).mean(0), atol=1e-12)
    assert stats["joints"][0]["state"] == pytest.approx(d["states"].mean())


def _obs(points: np.ndarray, category: str = "laptop") -> Observation:
    k = np.array([[200.0, 0, 32], [0, 200, 24], [0, 0, 1]])
    depth = np.ones((48, 64), np.float32)
    return Observation(depth, depth > 0, k, np.eye(4), category, Goal("lid", 1.9), points.astype(np.float32))


def test_the_estimate_is_the_mean_pose_at_the_observed_centroid(tmp_path: Path) -> None:
    d = _samples()
    stats = fit("laptop", d["points"], d["poses"], d["extents"], d["axes"], d["pivots"], d["states"])
    path = tmp_path / "laptop.json"
    path.write_text(json.dumps(stats))
    est = make_estimator(f"mean-pose:stats={path}")
    pts = np.random.default_rng(3).normal([0.3, -0.2, 0.9], 0.04, (100, 3))
    out = est.estimate(_obs(pts))
    c = pts.astype(np.float32).astype(np.float64).mean(0)
    for part, s in zip(out.parts, stats["parts"], strict=True):
        np.testing.assert_allclose(part.pose, make_pose(np.array(s["rotation"]), c + s["offset"]), atol=1e-6)
        np.testing.assert_allclose(part.extents, s["extents"])
    joint = out.joints[0]
    assert (joint.parent, joint.child, joint.type) == ("base", "lid", "revolute")
    np.testing.assert_allclose(joint.pivot, c + stats["joints"][0]["pivot_offset"], atol=1e-6)
    assert joint.state == pytest.approx(stats["joints"][0]["state"])
    # the same observation elsewhere moves the whole estimate with the centroid, nothing else
    moved = est.estimate(_obs(pts + np.array([0.1, 0.0, 0.0])))
    np.testing.assert_allclose(moved.parts[1].pose[:3, 3] - out.parts[1].pose[:3, 3], [0.1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(moved.parts[1].pose[:3, :3], out.parts[1].pose[:3, :3])


def test_bad_statistics_are_refused_before_any_episode(tmp_path: Path) -> None:
    d = _samples()
    stats = fit("laptop", d["points"], d["poses"], d["extents"], d["axes"], d["pivots"], d["states"])
    path = tmp_path / "s.json"
    path.write_text(json.dumps(stats))
    with pytest.raises(
        EstimatorError, match=r"of a 'laptop' with 2 parts, not a layout of a 'drawer' \(1 \+ 1 to 4 parts\)"
    ):
        MeanPoseEstimator(stats=str(path)).prepare("drawer")
    with pytest.raises(EstimatorError, match=r"cannot read statistics .*missing\.json"):
        MeanPoseEstimator(stats=str(tmp_path / "missing.json")).prepare("laptop")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(EstimatorError, match="cannot read statistics"):
        MeanPoseEstimator(stats=str(tmp_path / "bad.json")).prepare("laptop")
    with pytest.raises(EstimatorError, match="unknown category"):
        MeanPoseEstimator().prepare("toaster")
    with pytest.raises(EstimatorError, match="empty point cloud"):
        MeanPoseEstimator(stats=str(path)).estimate(_obs(np.zeros((0, 3))))


@pytest.mark.parametrize("category", ["drawer", "laptop"])
def test_the_shipped_statistics_load_for_every_category(category: str) -> None:
    stats = json.loads(CATEGORIES.get(category).mean_pose_path().read_text())
    spec = CATEGORIES.get(category)
    assert stats["category"] == category and len(stats["parts"]) - 1 in spec.child_counts
    assert stats["data"]["split"] == "train" and stats["samples"] >= 1000
    MeanPoseEstimator().prepare(category)
