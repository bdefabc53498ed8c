import numpy as np
import pytest
import torch

from dicart.network import DICArtNet, NetConfig, point_normals


def test_normals_of_a_tilted_plane_face_the_camera() -> None:
    rng = np.random.default_rng(0)
    n_true = np.array([0.2, -0.3, -1.0])
    n_true /= np.linalg.norm(n_true)  # facing the camera at the origin (the plane lies at z ~ 1)
    u = np.cross(n_true, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n_true, u)
    pts = np.array([0, 0, 1.0]) + rng.uniform(-0.2, 0.2, (512, 1)) * u + rng.uniform(-0.2, 0.2, (512, 1)) * v
    n = point_normals(torch.tensor(pts[None], dtype=torch.float32))[0].numpy()
    assert np.degrees(np.arccos(np.clip(n @ n_true, -1, 1))).max() < 0.1


def test_a_network_with_normals_refuses_points_alone() -> None:
    net = DICArtNet(NetConfig(n_parts=2, normals=True), steps=10)
    pts = torch.zeros(1, 64, 3)
    memory, g = net.encode(pts, torch.zeros(1, 64, 3))
    assert memory.shape[:2] == (1, 64) and g.shape == (1, 2 * net.config.point_width)
    with pytest.raises(ValueError, match="normals"):
        net.encode(pts)
