from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from mani_skill.utils.wrappers.gymnasium import CPUGymWrapper

import tasks
from tasks.base import TaskError
from tasks.noise import NoiseError, make_depth_noise
from tasks.points import object_points, visible_ratios


@pytest.mark.parametrize("task_id", tasks.TASK_IDS)
def test_env_checker_passes_on_numpy_view(task_id: str) -> None:
    env = CPUGymWrapper(gym.make(task_id, camera_width=64, camera_height=48))
    # skip_close_check: ManiSkill's TimeLimitWrapper cannot be re-made from the spec; close() is exercised below.
    check_env(env, skip_render_check=True, skip_close_check=True)
    obs, info = env.reset(seed=3)
    depth = obs["sensor_data"]["depth_camera"]["depth"]
    assert depth.dtype == np.float32 and depth.shape == (48, 64, 1)
    assert 0.05 < depth[depth > 0].min() and depth.max() < 3.0  # metres
    n_parts = 4 if task_id == "OpenDrawer-v1" else 2
    assert info["gt_part_poses"].shape == (n_parts, 4, 4)
    assert info["gt_joint_axes"].shape == (n_parts - 1, 3)
    env.close()


def _snapshot(env: Any, seed: int) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    env.reset(seed=seed)
    base = env.unwrapped
    cap = base.capture()
    return (
        cap.depth,
        cap.part_labels,
        base.ground_truth().to_dict() | {"target": base.target_part, "instance": base.asset.instance_id},
    )


def test_same_seed_gives_identical_depth_and_ground_truth(task_env: Any) -> None:
    d1, l1, g1 = _snapshot(task_env, 11)
    _snapshot(task_env, 12)
    d2, l2, g2 = _snapshot(task_env, 11)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(l1, l2)
    assert g1 == g2
    d3, _, g3 = _snapshot(task_env, 13)
    assert g3 != g1 and not np.array_equal(d3, d1)


def test_points_lie_in_their_ground_truth_boxes(task_env: Any) -> None:
    task_env.reset(seed=21)
    base = task_env.unwrapped
    cap = base.capture()
    pc = object_points(cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng(0))
    assert pc.points.shape == (1024, 3)
    gt = base.ground_truth().transformed(cap.extrinsics)
    for i, part in enumerate(gt.parts):
        local = (pc.points[pc.labels == i] - part.pose[:3, 3]) @ part.pose[:3, :3]
        if len(local) == 0:
            continue
        inside = np.all(np.abs(local) <= part.extents + 0.005, axis=1).mean()
        assert inside > 0.98, part.name
    ratios = visible_ratios(cap.part_labels, base.amodal_pixel_counts())
    assert np.all((ratios >= 0) & (ratios <= 1)) and ratios.max() > 0.1


def test_drawer_success_needs_the_target_only() -> None:
    env = gym.make("OpenDrawer-v1", obs_mode="none")
    env.reset(seed=4)
    base: Any = env.unwrapped
    i = base._joint_index[base.target_part]
    q = base.object.get_qpos().clone()
    q[0, i] += 0.16
    base.object.set_qpos(q)
    assert bool(base.evaluate()["success"][0])
    q[0, (i + 1) % 3] += 0.05
    base.object.set_qpos(q)
    assert not bool(base.evaluate()["success"][0])
    env.close()


def test_laptop_success_and_lid_is_held_by_friction() -> None:
    env = gym.make("OpenLaptop-v1", obs_mode="none")
    for seed in range(3):
        env.reset(seed=seed)
        base: Any = env.unwrapped
        start = base.joint_states()[0]
        hold = base.agent.robot.get_qpos()[0, :8].cpu().numpy()
        for _ in range(40):  # 2 s, the robot holding still away from the lid
            env.step(hold)
        assert abs(base.joint_states()[0] - start) < np.deg2rad(3)
        assert not bool(base.evaluate()["success"][0])
        base.object.set_qpos(torch.tensor([[np.deg2rad(112.0)]]))
        assert bool(base.evaluate()["success"][0])
    env.close()


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(TaskError, match="unknown split"):
        gym.make("OpenDrawer-v1", split="holdout")
    with pytest.raises(TaskError, match="num_envs=1"):
        gym.make("OpenLaptop-v1", num_envs=4)
    with pytest.raises(NoiseError, match="choose one of"):
        make_depth_noise("terrible")


def test_realistic_noise_is_seeded_and_bounded() -> None:
    noise = make_depth_noise("realistic")
    depth = np.full((40, 50), 0.8, np.float32)
    depth[:, 25:] = 1.2
    depth[:5] = 0.0
    a = noise.apply(depth, np.random.default_rng(1))
    b = noise.apply(depth, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert np.all(a[:5] == 0)
    valid = (a > 0) & (depth > 0)
    assert np.abs(a[valid] - depth[valid]).max() < 0.03
    assert (a[5:, 24:26] == 0).mean() > 0.2  # edge dropout
    np.testing.assert_array_equal(make_depth_noise("none").apply(depth, np.random.default_rng(0)), depth)
