"""The Euler convention on the tasks' own rendered poses (simulator)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dicart.frames import model_rotation
from dicart.model.tokenizer import EULER
from harness.contract.geometry import make_pose

pytestmark = pytest.mark.sim


def test_euler_convention_stays_away_from_gimbal_lock(task_env: Any) -> None:
    """On the tasks' own part rotations in the model's frame (dicart.frames, the default
    ``gravity``), the middle angle keeps a wide margin. That frame is the world's (cycled), so the
    margin holds for any viewpoint."""
    rots = []
    for seed in range(25):
        task_env.reset(seed=seed)
        base = task_env.unwrapped
        _, extrinsics = base.camera_params()
        frame = make_pose(model_rotation("gravity", extrinsics), np.zeros(3))
        gt = base.ground_truth().transformed(frame @ extrinsics)
        rots += [p.pose[:3, :3] for p in gt.parts]
        # wider joint states than the task starts with: drawers slide, lids open up to 120 deg
        if gt.category == "laptop":
            base_r = gt.parts[0].pose[:3, :3]
            for th in np.radians([0.0, 90.0, 120.0]):
                rots.append(base_r @ Rotation.from_rotvec([0.0, -th, 0.0]).as_matrix())
    middle = Rotation.from_matrix(np.stack(rots)).as_euler(EULER)[:, 1]
    assert np.degrees(np.pi / 2 - np.abs(middle).max()) > 30.0
