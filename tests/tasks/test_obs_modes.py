"""The standard ManiSkill observation modes, Gymnasium's env checker and ManiSkill's
RecordEpisode wrapper on apeloop's tasks (small 64x48 cameras to keep rendering cheap)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from mani_skill.utils import common
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper
from mani_skill.utils.wrappers.record import RecordEpisode

from harness.contract.geometry import backproject, invert_pose, transform_points
from tasks.base import ArticulatedTaskEnv
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv

pytestmark = pytest.mark.sim

W, H = 64, 48
MODES = ("none", "state", "state_dict", "rgbd", "depth+segmentation", "pointcloud")
DRAWER, LAPTOP = OpenDrawerEnv.category.task_id, OpenLaptopEnv.category.task_id


@pytest.fixture(scope="module")
def make() -> Iterator[Any]:
    """``make(task, mode, **kwargs)``: one cached environment per set of arguments."""
    envs: dict[tuple[Any, ...], Any] = {}

    def _make(task: str, mode: str, **kwargs: Any) -> Any:
        key = (task, mode, *sorted(kwargs.items()))
        if key not in envs:
            envs[key] = gym.make(task, obs_mode=mode, camera_width=W, camera_height=H, **kwargs)
        return envs[key]

    yield _make
    for env in envs.values():
        env.close()


def _unbatched(obs: Any) -> Any:
    """The numpy value of the one environment, as the observation space describes it."""
    if isinstance(obs, dict):
        return common.to_numpy(common.index_dict_array(obs, 0, inplace=False))
    return obs[0].numpy()


def _camera(obs: dict[str, Any]) -> dict[str, torch.Tensor]:
    return obs["sensor_data"]["depth_camera"]  # type: ignore[no-any-return]


@pytest.mark.parametrize("mode", MODES)
def test_every_mode_has_its_keys_shapes_and_space(make: Any, mode: str) -> None:
    env = make(DRAWER, mode)
    obs, info = env.reset(seed=3)
    base: ArticulatedTaskEnv = env.unwrapped
    n_parts = len(base.asset.part_names)
    if mode == "none":
        assert obs == {}
        return
    if mode == "state":
        assert obs.shape == (1, 25) and obs.dtype == torch.float32
        np.testing.assert_array_equal(obs[0, :9].numpy(), base.robot_state().qpos.astype(np.float32))
    else:
        assert obs["agent"]["qpos"].shape == (1, 9) and obs["extra"]["tcp_pose"].shape == (1, 7)
    if mode in ("state", "state_dict"):
        assert mode == "state" or set(obs) == {"agent", "extra"}
    elif mode == "pointcloud":
        assert "sensor_data" not in obs
        pcd = obs["pointcloud"]
        assert set(pcd) == {"xyzw", "rgb", "segmentation"}
        assert pcd["xyzw"].shape == (1, W * H, 4) and pcd["xyzw"].dtype == torch.float32
        assert pcd["rgb"].shape == (1, W * H, 3) and pcd["rgb"].dtype == torch.uint8
        assert pcd["segmentation"].shape == (1, W * H, 1) and pcd["segmentation"].dtype == torch.int16
        on_object = pcd["segmentation"][0, :, 0] >= 0
        assert on_object.sum() > 50
        assert torch.isfinite(pcd["xyzw"][0, on_object]).all() and (pcd["xyzw"][0, on_object, 3] == 1).all()
        assert set(pcd["segmentation"].unique().tolist()) <= set(range(-1, n_parts))
    else:
        cam = _camera(obs)
        want = {"rgb", "depth"} if mode == "rgbd" else {"depth", "segmentation"}
        assert set(cam) == want
        assert cam["depth"].shape == (1, H, W, 1) and cam["depth"].dtype == torch.float32
        depth = cam["depth"].numpy()
        assert 0.05 < depth[depth > 0].min() and depth.max() < 3.0  # metres, within the camera's range
        if "rgb" in want:
            assert cam["rgb"].shape == (1, H, W, 3) and cam["rgb"].dtype == torch.uint8
            assert cam["rgb"].float().std() > 5.0  # a rendered picture, not a blank
        if "segmentation" in want:
            assert cam["segmentation"].shape == (1, H, W, 1) and cam["segmentation"].dtype == torch.int16
            assert set(cam["segmentation"].unique().tolist()) == set(range(-1, n_parts))
        assert set(obs["sensor_param"]["depth_camera"]) == {"intrinsic_cv", "extrinsic_cv", "cam2world_gl"}
    assert base.single_observation_space.contains(_unbatched(obs))
    action = env.action_space.sample()
    obs2, reward, terminated, truncated, info = env.step(action)
    assert base.single_observation_space.contains(_unbatched(obs2))
    assert reward.shape == (1,) and terminated.dtype == torch.bool and truncated.dtype == torch.bool
    assert info["gt_part_poses"].shape == (1, n_parts, 4, 4) and info["gt_joint_axes"].shape == (1, n_parts - 1, 3)
    assert info["target_index"].shape == (1,) and info["progress"].shape == (1,) and info["success"].dtype == torch.bool


@pytest.mark.parametrize("mode", ["rgbd", "depth+segmentation"])
def test_depth_modes_carry_the_capture(make: Any, mode: str) -> None:
    env = make(LAPTOP, mode)
    obs, _ = env.reset(seed=4)
    cap = env.unwrapped.capture()
    cam = _camera(obs)
    np.testing.assert_array_equal(cam["depth"][0, ..., 0].numpy(), cap.depth)
    if "segmentation" in cam:
        np.testing.assert_array_equal(cam["segmentation"][0, ..., 0].numpy(), cap.part_labels)
    np.testing.assert_allclose(
        obs["sensor_param"]["depth_camera"]["intrinsic_cv"][0].numpy(), cap.intrinsics, atol=1e-4
    )


def test_depth_noise_applies_to_the_observation(make: Any) -> None:
    clean, noisy = make(DRAWER, "depth+segmentation"), make(DRAWER, "depth+segmentation", depth_noise="realistic")
    d0 = _camera(clean.reset(seed=5)[0])["depth"].numpy()
    first = _camera(noisy.reset(seed=5)[0])
    again = _camera(noisy.reset(seed=5)[0])
    d1, labels = first["depth"].numpy(), first["segmentation"].numpy()
    np.testing.assert_array_equal(d1, again["depth"].numpy())  # seeded
    assert not np.array_equal(d0, d1) and np.abs(d1 - d0)[(d0 > 0) & (d1 > 0)].max() < 0.05
    assert np.all(labels[d1 == 0] == -1)


@pytest.mark.parametrize("task", [DRAWER, LAPTOP])
def test_pointcloud_is_the_back_projected_depth(make: Any, task: str) -> None:
    env = make(task, "pointcloud")
    obs, _ = env.reset(seed=6)
    base: ArticulatedTaskEnv = env.unwrapped
    cap = base.capture()
    xyz = obs["pointcloud"]["xyzw"][0, :, :3].numpy().reshape(H, W, 3)
    seg = obs["pointcloud"]["segmentation"][0, :, 0].numpy().reshape(H, W)
    np.testing.assert_array_equal(seg, cap.part_labels)
    # The task's intrinsics follow OpenCV (pixel centres at integer coordinates), so the
    # estimator's back-projection lands on the renderer's own points.
    np.testing.assert_allclose(cap.intrinsics[:2, 2], [W / 2 - 0.5, H / 2 - 0.5])
    v, u = np.nonzero(cap.mask)
    expected = transform_points(invert_pose(cap.extrinsics), backproject(cap.depth, cap.intrinsics, cap.mask))
    assert np.abs(xyz[v, u] - expected).max() < 1.5e-3  # millimetre textures on both sides
    gt = base.ground_truth()
    for label, part in enumerate(gt.parts):
        local = (xyz[seg == label] - part.pose[:3, 3]) @ part.pose[:3, :3]
        assert np.all(np.abs(local) <= part.extents + 0.006), part.name


@pytest.mark.parametrize(("task", "mode"), [(DRAWER, "depth+segmentation"), (LAPTOP, "pointcloud"), (DRAWER, "state")])
def test_gymnasium_env_checker_passes(task: str, mode: str) -> None:
    """Gymnasium's checker on ManiSkill's single-environment numpy view (CPUGymWrapper).

    The bare ManiSkill environment returns batched torch tensors (leading dimension num_envs),
    which are not members of its unbatched numpy ``single_observation_space``, so the checker
    cannot run on it directly; test_every_mode_has_its_keys_shapes_and_space checks the same
    properties on the bare environment by hand (spaces contain the values, step's return
    types) and test_seeded_reset_is_reproducible_on_the_bare_env its seeding. Its close check
    is skipped: ManiSkill's TimeLimitWrapper cannot be re-made from the spec the checker uses.
    """
    env = CPUGymWrapper(gym.make(task, obs_mode=mode, camera_width=W, camera_height=H))
    check_env(env, skip_render_check=True, skip_close_check=True)
    env.close()


@pytest.mark.parametrize("mode", ["state_dict", "depth+segmentation"])
def test_seeded_reset_is_reproducible_on_the_bare_env(make: Any, mode: str) -> None:
    env = make(DRAWER, mode)
    a, _ = env.reset(seed=8)
    env.reset(seed=9)
    b, _ = env.reset(seed=8)
    a, b = common.flatten_dict_keys(a), common.flatten_dict_keys(b)
    assert set(a) == set(b)
    for key in a:
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0, msg=key)


@pytest.mark.parametrize("mode", ["depth+segmentation", "pointcloud"])
def test_record_episode_writes_trajectory_and_video(tmp_path: Path, mode: str) -> None:
    """Video from the human render camera (render_mode="rgb_array"), which SAPIEN renders on
    the CPU too."""
    env = gym.make(DRAWER, obs_mode=mode, camera_width=W, camera_height=H, render_mode="rgb_array")
    env = RecordEpisode(env, str(tmp_path), save_video=True, trajectory_name="traj", video_fps=20)
    env.reset(seed=10)
    for _ in range(4):
        env.step(env.action_space.sample())
    qpos = env.unwrapped.robot_state().qpos
    env.close()
    assert (tmp_path / "traj.h5").is_file() and (tmp_path / "traj.json").is_file()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
    meta = json.loads((tmp_path / "traj.json").read_text())
    assert meta["env_info"]["env_id"] == DRAWER and meta["episodes"][0]["episode_seed"] == 10
    with h5py.File(tmp_path / "traj.h5") as h5:
        traj = h5["traj_0"]
        assert traj["actions"].shape == (4, 8)
        assert set(traj["env_states/articulations"]) == {"object", "panda"}
        panda = traj["env_states/articulations/panda"][-1]  # pose (7), velocities (6), qpos, qvel
        np.testing.assert_allclose(panda[13:22], qpos, atol=1e-6)
        names: list[str] = []
        traj["obs"].visit(names.append)
        assert ("pointcloud/xyzw" if mode == "pointcloud" else "sensor_data/depth_camera/depth") in names
