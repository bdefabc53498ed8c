"""The task API the harness drives (tasks.base.ArticulatedTaskEnv), on both tasks, with the
session's obs_mode="none" environments: the estimator's observation, the robot state, the goal,
the ground truth, the visible ratio, seeding and the reference episodes."""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from harness.contract import CATEGORIES, ContractError, Goal, Observation, RobotState
from harness.contract.geometry import invert_pose, transform_points
from tasks.assets.asset import ProceduralAsset
from tasks.assets.splits import make_instance
from tasks.base import ArticulatedTaskEnv, Capture, TaskError
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv
from tasks.points import backproject, object_points
from tests.reproducibility import differences, reference_tolerance

pytestmark = pytest.mark.sim

REFERENCE = Path(__file__).parents[1] / "fixtures" / "reference" / "records.jsonl.gz"


def test_reset_reproduces_the_reference_episodes(task_env: Any) -> None:
    """What a reset decides (object, target, ground truth, camera, visibility) is what the code
    before the package reshape recorded for the same seeds."""
    rel, abs_ = reference_tolerance()
    tolerance = (max(rel, 1e-7), max(abs_, 1e-9))  # at least the round-off of float32 reads
    base: ArticulatedTaskEnv = task_env.unwrapped
    rows = [json.loads(line) for line in gzip.open(REFERENCE, "rt")]
    wanted = {r["record"]["seed"]: r["record"] for r in rows if r["task"] == base.category.task_id}
    assert sorted(wanted) == [0, 1, 2]
    problems: list[str] = []
    for seed, want in wanted.items():
        task_env.reset(seed=seed)
        cap = base.capture()
        got = {
            "instance": base.instance_id,
            "target_part": base.target_part,
            "ground_truth": base.ground_truth().to_dict(),
            "camera_extrinsics": cap.extrinsics.tolist(),
            "visible_ratio": base.visible_ratio(cap),
        }
        problems += differences(got, {k: want[k] for k in got}, f"seed {seed}", tolerance)
    assert not problems, "\n".join(problems[:20])


def test_observe_is_the_back_projected_capture(task_env: Any) -> None:
    task_env.reset(seed=5)
    base: ArticulatedTaskEnv = task_env.unwrapped
    cap = base.capture()
    obs, labels = base.observe_labelled(cap, n_points=500)
    assert isinstance(obs, Observation) and obs.points.shape == (500, 3) and obs.points.dtype == np.float32
    assert labels.shape == (500,) and labels.dtype == np.int16
    assert obs.category == base.category.name == base.ground_truth().category
    assert obs.goal == Goal(base.target_part, base.success_amount) == base.goal
    np.testing.assert_array_equal(obs.depth, cap.depth)
    np.testing.assert_array_equal(obs.mask, cap.part_labels >= 0)
    np.testing.assert_array_equal(obs.intrinsics, cap.intrinsics)
    np.testing.assert_array_equal(obs.extrinsics, cap.extrinsics)
    # every point is the back-projection of an object pixel, and carries that pixel's label
    v, u = np.nonzero(cap.mask & (cap.depth > 0))
    pixels = backproject(cap.depth, cap.intrinsics, cap.mask).astype(np.float32)
    index = {tuple(p): i for i, p in enumerate(pixels)}
    found = [index.get(tuple(p)) for p in obs.points]
    assert None not in found
    hits = np.array(found, dtype=np.int64)
    np.testing.assert_array_equal(labels, cap.part_labels[v[hits], u[hits]])
    # reprojected, the points land on their pixels
    uvw = obs.points.astype(np.float64) @ cap.intrinsics.T
    np.testing.assert_allclose(uvw[:, 0] / uvw[:, 2], u[hits], atol=1e-3)
    np.testing.assert_allclose(uvw[:, 1] / uvw[:, 2], v[hits], atol=1e-3)


def test_observe_resamples_from_the_episode_seed(task_env: Any) -> None:
    task_env.reset(seed=6)
    base: ArticulatedTaskEnv = task_env.unwrapped
    first, second = base.observe(), base.observe()
    np.testing.assert_array_equal(first.points, second.points)
    cap = base.capture()
    # the default generator is the harness's: the episode seed's stream 17
    want = object_points(cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng([6, 17]), 1024)
    np.testing.assert_array_equal(base.observe(cap).points, want.points)
    other = base.observe(cap, rng=np.random.default_rng(0))
    assert not np.array_equal(other.points, first.points)


def test_observe_refuses_an_unusable_frame(task_env: Any) -> None:
    task_env.reset(seed=7)
    base: ArticulatedTaskEnv = task_env.unwrapped
    cap = base.capture()
    empty = Capture(np.zeros_like(cap.depth), cap.part_labels, cap.intrinsics, cap.extrinsics)
    with pytest.raises(ContractError, match="not in view"):
        base.observe(empty)
    nan = Capture(np.full_like(cap.depth, np.nan), cap.part_labels, cap.intrinsics, cap.extrinsics)
    with pytest.raises(ContractError, match="NaN"):
        base.observe(nan)


def test_robot_state_reads_the_simulator(task_env: Any) -> None:
    task_env.reset(seed=8)
    base: ArticulatedTaskEnv = task_env.unwrapped
    state = base.robot_state()
    assert isinstance(state, RobotState)
    assert state.qpos.shape == (9,) and state.tcp.shape == (3,) and state.base_pose.shape == (4, 4)
    assert state.qpos.dtype == np.float64 and state.tcp.dtype == np.float64
    np.testing.assert_array_equal(state.qpos, base.agent.robot.get_qpos()[0].numpy())
    assert state.finger_gap == float(base.agent.robot.get_qpos()[0, 7:].sum())
    assert state.finger_gap == pytest.approx(0.08, abs=1e-4)  # the gripper starts open
    np.testing.assert_allclose(state.base_pose[:3, 3], [-0.615, 0.0, -0.35], atol=1e-6)
    np.testing.assert_allclose(state.base_pose[:3, :3], np.eye(3), atol=1e-6)
    np.testing.assert_allclose(state.tcp, base.agent.tcp.pose.p[0].numpy(), atol=1e-7)
    assert 0.0 < state.tcp[2] < 0.6  # the retracted start pose, above the table


def test_visible_ratio_covers_every_part(task_env: Any) -> None:
    task_env.reset(seed=9)
    base: ArticulatedTaskEnv = task_env.unwrapped
    ratios = base.visible_ratio(base.capture())
    assert list(ratios) == list(base.asset.part_names)
    assert all(isinstance(r, float) and 0.0 <= r <= 1.0 for r in ratios.values())
    assert max(ratios.values()) > 0.1


def test_category_is_the_contracts(task_env: Any) -> None:
    base: ArticulatedTaskEnv = task_env.unwrapped
    task_env.reset(seed=10)
    assert CATEGORIES.get(base.category.name) is base.category
    assert base.spec is not None and base.spec.id == base.category.task_id
    assert base.category.layout_problem(base.asset.part_names) is None
    assert base.success_amount == base.category.success_amount
    assert {j.type for j in base.ground_truth().joints} == {base.category.joint_type}
    assert base.instance_id == base.asset.instance_id and base.instance_id.startswith(f"{base.category.name}/test/")


def _snapshot(env: Any, seed: int) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    env.reset(seed=seed)
    base = env.unwrapped
    cap = base.capture()
    gt = base.ground_truth().to_dict()
    return cap.depth, cap.part_labels, gt | {"target": base.target_part, "instance": base.instance_id}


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
    base: ArticulatedTaskEnv = task_env.unwrapped
    obs, labels = base.observe_labelled()
    gt = base.ground_truth().transformed(obs.extrinsics)
    for i, part in enumerate(gt.parts):
        local = (obs.points[labels == i] - part.pose[:3, 3]) @ part.pose[:3, :3]
        if len(local) == 0:
            continue
        inside = np.all(np.abs(local) <= part.extents + 0.005, axis=1).mean()
        assert inside > 0.98, part.name
    world = transform_points(invert_pose(obs.extrinsics), obs.points)
    assert np.all(world[:, 2] > -0.01)  # on or above the table top


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(TaskError, match="unknown split"):
        gym.make("OpenDrawer-v2", split="holdout")
    with pytest.raises(TaskError, match="outside split"):
        gym.make("OpenDrawer-v2", split="val", instance=200)
    with pytest.raises(TaskError, match="num_envs=1"):
        gym.make("OpenLaptop-v2", num_envs=4)
    with pytest.raises(TaskError, match="unknown depth noise"):
        gym.make("OpenLaptop-v2", depth_noise="terrible")


@pytest.mark.parametrize(("cls", "other"), [(OpenDrawerEnv, "laptop"), (OpenLaptopEnv, "drawer")])
def test_an_asset_of_another_category_is_refused(cls: type[ArticulatedTaskEnv], other: str) -> None:
    asset = ProceduralAsset(make_instance(other, "test", 0))
    with pytest.raises(TaskError, match=f"is a '{other}'; this task needs a '{cls.category.name}'"):
        gym.make(cls.category.task_id, asset=asset, obs_mode="none")
