"""A user URDF asset in a task: given as a loaded asset or as its directory."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tasks.assets.urdf import UrdfError, load_urdf_asset
from tasks.errors import TaskError
from tasks.open_laptop import OpenLaptopEnv
from tests.tasks.user_asset import write_asset

pytestmark = pytest.mark.sim


def test_urdf_asset_directory_loads_into_the_laptop_task(tmp_path: Path) -> None:
    d = write_asset(tmp_path / "notebook")
    env = gym.make(OpenLaptopEnv.category.task_id, obs_mode="none", asset=str(d))
    env.reset(seed=2)
    base: Any = env.unwrapped
    assert base.instance_id == "urdf/notebook" and base.asset.urdf == load_urdf_asset(d).urdf
    gt = base.ground_truth()
    assert [p.name for p in gt.parts] == ["base", "lid"] and len(gt.joints) == 1
    assert gt.joints[0].type == "revolute" and 0.5 < gt.joints[0].state < 1.25
    assert gt.parts[0].pose[2, 3] == pytest.approx(0.01, abs=1e-4)  # the base box stands on the table
    obs, labels = base.observe_labelled(rng=np.random.default_rng(0))
    cam_gt = gt.transformed(obs.extrinsics)
    for i, part in enumerate(cam_gt.parts):
        local = (obs.points[labels == i] - part.pose[:3, 3]) @ part.pose[:3, :3]
        assert np.all(np.abs(local) <= part.extents + 0.004), part.name
    env.close()


def test_a_broken_or_foreign_asset_directory_is_refused(tmp_path: Path) -> None:
    broken = write_asset(tmp_path / "broken", mesh=False)
    with pytest.raises(UrdfError, match=r"lid.obj does not exist"):
        gym.make(OpenLaptopEnv.category.task_id, obs_mode="none", asset=str(broken))
    cabinet = write_asset(tmp_path / "cabinet", category="drawer")
    with pytest.raises(TaskError, match=r"cabinet: the asset is a 'drawer'"):
        gym.make(OpenLaptopEnv.category.task_id, obs_mode="none", asset=cabinet)
