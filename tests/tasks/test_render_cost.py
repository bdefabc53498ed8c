"""What makes apeloop's resets, renders and steps cheap changes nothing they produce: the depth
shader pack renders ManiSkill's ``minimal`` depth and labels bit for bit, the scenes a reset
drops are still freed, and the ground truth in every step's ``info`` is the checked ground truth."""

from __future__ import annotations

import gc
import weakref
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from mani_skill.envs.utils.observations import parse_obs_mode_to_struct
from mani_skill.render.shaders import PREBUILT_SHADER_CONFIGS

import tasks.envs  # noqa: F401  (registers the tasks)
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv
from tasks.sensing import CAMERA, DEPTH_SHADER, FULL_GC_EVERY, shader_for

TASKS = (OpenDrawerEnv.category.task_id, OpenLaptopEnv.category.task_id)


@pytest.mark.unit
@pytest.mark.parametrize(
    ("mode", "pack"),
    [
        ("none", "depth"),
        ("state", "depth"),
        ("depth+segmentation", "depth"),
        ("depth", "depth"),
        ("segmentation", "depth"),
        ("rgbd", "minimal"),
        ("rgb", "minimal"),
        ("pointcloud", "minimal"),
        ("sensor_data", "minimal"),
    ],
)
def test_the_depth_pack_serves_every_mode_without_colour(mode: str, pack: str) -> None:
    want = DEPTH_SHADER if pack == "depth" else PREBUILT_SHADER_CONFIGS["minimal"]
    assert shader_for(parse_obs_mode_to_struct(mode).visual, mode) is want


@pytest.fixture(scope="module", params=TASKS)
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[Any, Any]]:
    """The same task rendering through the depth pack (``none``) and through ``minimal`` (``rgbd``)."""
    envs = tuple(gym.make(request.param, obs_mode=m, control_mode="pd_joint_pos") for m in ("none", "rgbd"))
    yield envs[0].unwrapped, envs[1].unwrapped
    for env in envs:
        env.close()


@pytest.mark.sim
def test_depth_pack_renders_minimal_depth_and_labels_bit_for_bit(pair: tuple[Any, Any]) -> None:
    depth_env, minimal_env = pair
    assert depth_env._sensors[CAMERA].config.shader_config is DEPTH_SHADER
    assert minimal_env._sensors[CAMERA].config.shader_config.shader_pack == "minimal"
    for seed in (3, 4, 5):
        depth_env.reset(seed=seed)
        minimal_env.reset(seed=seed)
        (d1, s1), (d2, s2) = depth_env._render_raw(), minimal_env._render_raw()
        assert np.count_nonzero(d1) > 1000 and np.count_nonzero(s1 >= 0) > 1000
        np.testing.assert_array_equal(d1, d2)
        np.testing.assert_array_equal(s1, s2)
        # hidden bodies (visibility 0) are dropped the same way: the amodal renders agree
        np.testing.assert_array_equal(depth_env.amodal_pixel_counts(), minimal_env.amodal_pixel_counts())


@pytest.mark.sim
def test_step_info_carries_the_checked_ground_truth(pair: tuple[Any, Any]) -> None:
    env = pair[0]
    env.reset(seed=8)
    action = env.agent.robot.get_qpos()[0, :8].cpu().numpy()
    for _ in range(3):
        info = env.step(action)[-1]
    gt = env.ground_truth()
    np.testing.assert_array_equal(info["gt_part_poses"][0].numpy(), np.stack([p.pose for p in gt.parts]))
    np.testing.assert_array_equal(info["gt_part_extents"][0].numpy(), np.stack([p.extents for p in gt.parts]))
    np.testing.assert_array_equal(info["gt_joint_axes"][0].numpy(), np.stack([j.axis for j in gt.joints]))
    np.testing.assert_array_equal(info["gt_joint_pivots"][0].numpy(), np.stack([j.pivot for j in gt.joints]))
    np.testing.assert_array_equal(info["gt_joint_states"][0].numpy(), [j.state for j in gt.joints])
    limits = np.stack([j.limits for j in gt.joints])
    assert np.all(limits[:, 0] == 0.0) and np.all(limits[:, 1] > 0.0)


@pytest.mark.sim
def test_dropped_scenes_are_freed_by_the_periodic_collection() -> None:
    env = gym.make(TASKS[0], obs_mode="none")
    base = env.unwrapped
    gc.disable()  # the automatic collector must not do the work under test
    try:
        dropped = []
        for seed in range(2 * FULL_GC_EVERY):
            dropped.append(weakref.ref(base.scene))
            env.reset(seed=seed)  # every reset draws a new object: a new scene
            alive = sum(r() is not None for r in dropped)
            assert alive <= FULL_GC_EVERY
        assert alive > 0  # between collections the dropped scenes wait (the time saved)
        env.close()
        assert all(r() is None for r in dropped)
    finally:
        gc.enable()
