"""The tasks' camera: a rig fixed to the robot's table, and the wide preset around the object."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from harness.contract.geometry import invert_pose
from tasks.base import TaskError
from tasks.kits import DRAWER, LAPTOP
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv
from tasks.viewpoints import WIDE_VIEWPOINT, CameraRig, ViewSphere


@pytest.mark.unit
def test_a_rig_jitters_within_its_bounds_around_its_nominal_pose() -> None:
    rig = CameraRig(eye=(1.0, 2.0, 3.0), target=(0.0, 0.0, 0.5), eye_jitter=0.03, target_jitter=0.01)
    rng = np.random.default_rng(0)
    draws = [rig.sample(rng) for _ in range(500)]
    eyes, targets = np.array([d[0] for d in draws]), np.array([d[1] for d in draws])
    assert np.abs(eyes - [1.0, 2.0, 3.0]).max() <= 0.03 and np.abs(eyes - [1.0, 2.0, 3.0]).max() > 0.025
    assert np.abs(targets - [0.0, 0.0, 0.5]).max() <= 0.01
    assert np.std(eyes, axis=0).min() > 0.01  # every axis jitters


@pytest.mark.unit
def test_the_wide_sphere_draws_its_documented_ranges() -> None:
    sphere = ViewSphere(azimuth_deg=(-60.0, 60.0), elevation_deg=(20.0, 50.0), distance=(0.8, 1.2), target_jitter=0.0)
    centre = np.array([0.2, -0.1, 0.3])
    rng = np.random.default_rng(1)
    rig_direction = np.array([0.0, -1.0, 0.7])  # azimuth 0 points along -y
    for _ in range(300):
        eye, target = sphere.sample(rng, centre, rig_direction)
        np.testing.assert_allclose(target, centre)
        v = eye - centre
        d = np.linalg.norm(v)
        assert 0.8 <= d <= 1.2
        assert 20.0 - 1e-9 <= np.degrees(np.arcsin(v[2] / d)) <= 50.0 + 1e-9
        az = np.degrees(np.arctan2(v[1], v[0])) - (-90.0)
        assert -60.0 - 1e-9 <= (az + 180) % 360 - 180 <= 60.0 + 1e-9


@pytest.mark.unit
def test_an_unknown_viewpoint_is_refused() -> None:
    with pytest.raises(TaskError, match="unknown viewpoint 'sideways'"):
        OpenDrawerEnv(viewpoint="sideways")


def _camera_and_root(env: Any, seed: int) -> tuple[np.ndarray, np.ndarray]:
    env.reset(seed=seed)
    base = env.unwrapped
    _, extrinsics = base.camera_params()
    gt = base.ground_truth()
    return invert_pose(extrinsics), gt.parts[0].pose


@pytest.mark.sim
@pytest.mark.parametrize("cls", [OpenDrawerEnv, OpenLaptopEnv])
def test_the_rig_stays_put_while_the_object_turns(cls: type) -> None:
    """World-fixed camera: its centre stays within the rig's jitter of the nominal eye over many
    episodes, while the object's rotation seen from the camera spreads by tens of degrees (a
    constant guess is >= 15 deg off on average)."""
    task = DRAWER.task_id if cls is OpenDrawerEnv else LAPTOP.task_id
    env = gym.make(task, obs_mode="none")
    try:
        cams, rel = [], []
        for seed in range(24):
            cam, root = _camera_and_root(env, seed)
            cams.append(cam[:3, 3])
            rel.append((invert_pose(cam) @ root)[:3, :3])
    finally:
        env.close()
    cams_a = np.array(cams)
    rig = cls.CAMERA_RIG
    assert np.abs(cams_a - np.asarray(rig.eye)).max() <= rig.eye_jitter + 1e-5
    mean = Rotation.from_matrix(np.array(rel)).mean()
    spread = (Rotation.from_matrix(np.array(rel)) * mean.inv()).magnitude()
    assert np.degrees(spread).mean() >= 15.0


@pytest.mark.sim
def test_the_wide_viewpoint_sees_the_object_from_around_it() -> None:
    env = gym.make(LAPTOP.task_id, obs_mode="none", viewpoint="wide")
    try:
        for seed in range(6):
            cam, root = _camera_and_root(env, seed)
            d = np.linalg.norm(cam[:3, 3] - root[:3, 3])
            assert WIDE_VIEWPOINT.distance[0] - 0.1 <= d <= WIDE_VIEWPOINT.distance[1] + 0.1
            obs = env.unwrapped.observe()  # the object is in view: a non-empty cloud
            assert len(obs.points) == 1024
    finally:
        env.close()
