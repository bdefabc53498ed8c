"""DICArt's model frame: the camera turned into the world's (cycled) axes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dicart.frames import model_rotation, to_model_frame
from harness.contract.geometry import invert_pose, make_pose

pytestmark = pytest.mark.unit


def _extrinsics(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cam_to_world = make_pose(Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3))
    return invert_pose(cam_to_world)


def test_the_gravity_frame_maps_world_axes_to_the_cycled_model_axes() -> None:
    for seed in range(5):
        e = _extrinsics(seed)
        f = model_rotation("gravity", e)
        world_to_cam = e[:3, :3]
        # a world direction seen by the camera, then turned into the model frame
        for world, model in [([0, 1, 0], [1, 0, 0]), ([0, 0, 1], [0, 1, 0]), ([1, 0, 0], [0, 0, 1])]:
            np.testing.assert_allclose(f @ (world_to_cam @ np.array(world, float)), model, atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(f), 1.0)
    np.testing.assert_array_equal(model_rotation("camera", _extrinsics(0)), np.eye(3))
    batch = np.stack([_extrinsics(s) for s in range(3)])
    np.testing.assert_allclose(model_rotation("gravity", batch)[2], model_rotation("gravity", batch[2]))
    with pytest.raises(ValueError, match="frame must be one of"):
        model_rotation("object", np.eye(4))


def test_a_dataset_turns_as_one_rigid_body() -> None:
    """Points, poses, axes and pivots turn together: a point's coordinates in its part's frame,
    and its distance to the joint axis, are the same in both frames."""
    rng = np.random.default_rng(1)
    n = 4
    poses = np.tile(np.eye(4), (n, 2, 1, 1))
    poses[:, :, :3, :3] = Rotation.random(n * 2, random_state=2).as_matrix().reshape(n, 2, 3, 3)
    poses[:, :, :3, 3] = rng.normal(size=(n, 2, 3))
    data = {
        "points": rng.normal(size=(n, 16, 3)).astype(np.float32),
        "poses": poses.astype(np.float32),
        "axes": rng.normal(size=(n, 1, 3)).astype(np.float32),
        "pivots": rng.normal(size=(n, 1, 3)).astype(np.float32),
        "extrinsics": np.stack([_extrinsics(s) for s in range(n)]),
        "states": np.zeros((n, 1), np.float32),
    }
    out = to_model_frame(data, "gravity")
    assert to_model_frame(data, "camera") is data
    for i in range(n):
        for p in range(2):
            local_cam = (data["points"][i] - data["poses"][i, p, :3, 3]) @ data["poses"][i, p, :3, :3]
            local_mod = (out["points"][i] - out["poses"][i, p, :3, 3]) @ out["poses"][i, p, :3, :3]
            np.testing.assert_allclose(local_mod, local_cam, atol=1e-4)
        f = model_rotation("gravity", data["extrinsics"][i])
        np.testing.assert_allclose(out["axes"][i, 0], f @ data["axes"][i, 0], atol=1e-5)
        np.testing.assert_allclose(out["pivots"][i, 0], f @ data["pivots"][i, 0], atol=1e-5)
    assert out["points"].dtype == np.float32 and out["poses"].dtype == np.float32
    np.testing.assert_array_equal(out["states"], data["states"])
