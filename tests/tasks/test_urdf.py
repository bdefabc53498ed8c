import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tasks.assets.urdf import UrdfError, load_urdf_asset
from tasks.points import object_points

URDF = """<?xml version="1.0"?>
<robot name="notebook">
  <link name="link_0">
    <collision><origin xyz="0.01 0 0.02"/><geometry><box size="0.24 0.32 0.02"/></geometry></collision>
    <visual><origin xyz="0.01 0 0.02"/><geometry><box size="0.24 0.32 0.02"/></geometry></visual>
  </link>
  <link name="link_1">
    <collision><origin xyz="0.115 0 0.004"/><geometry><mesh filename="lid.obj"/></geometry></collision>
    <visual><origin xyz="0.115 0 0.004"/><geometry><mesh filename="lid.obj"/></geometry></visual>
  </link>
  <joint name="hinge" type="revolute">
    <origin xyz="-0.11 0 0.031" rpy="0 0 0"/>
    <parent link="link_0"/><child link="link_1"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="2.4" effort="10" velocity="1"/>
  </joint>
</robot>
"""


def _cube_obj(half: tuple[float, float, float]) -> str:
    v = [(sx * half[0], sy * half[1], sz * half[2]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in faces]
    return "\n".join(lines) + "\n"


def _write_asset(d: Path, urdf: str = URDF, mesh: bool = True, parts: dict[str, str] | None = None) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "mobility.urdf").write_text(urdf)
    (d / "semantics.txt").write_text("link_0 free base\nlink_1 hinge lid\n")
    if mesh:
        (d / "lid.obj").write_text(_cube_obj((0.115, 0.16, 0.004)))
    mapping = {
        "category": "laptop",
        "parts": parts or {"base": "link_0", "lid": "link_1"},
        "handles": {
            "lid": {"center": [0.115, 0, 0], "axis": [0, 1, 0], "normal": [1, 0, 0], "length": 0.15, "thickness": 0.008}
        },
    }
    (d / "apeloop.json").write_text(json.dumps(mapping))
    return d


def test_urdf_asset_loads_into_the_laptop_task(tmp_path: Path) -> None:
    asset = load_urdf_asset(_write_asset(tmp_path / "notebook"))
    np.testing.assert_allclose(asset.extents["base"], [0.12, 0.16, 0.01], atol=1e-9)
    np.testing.assert_allclose(asset.extents["lid"], [0.115, 0.16, 0.004], atol=1e-9)
    np.testing.assert_allclose(asset.part_offsets["lid"][:3, 3], [0.115, 0, 0.004], atol=1e-9)
    env = gym.make("OpenLaptop-v1", obs_mode="none", asset=asset)
    env.reset(seed=2)
    base: Any = env.unwrapped
    gt = base.ground_truth()
    assert [p.name for p in gt.parts] == ["base", "lid"] and len(gt.joints) == 1
    assert gt.joints[0].type == "revolute" and 0.5 < gt.joints[0].state < 1.25
    assert gt.parts[0].pose[2, 3] == pytest.approx(0.01, abs=1e-4)  # the base box stands on the table
    cap = base.capture()
    pc = object_points(cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng(0))
    cam_gt = gt.transformed(cap.extrinsics)
    for i, part in enumerate(cam_gt.parts):
        local = (pc.points[pc.labels == i] - part.pose[:3, 3]) @ part.pose[:3, :3]
        assert np.all(np.abs(local) <= part.extents + 0.004), part.name
    env.close()


def test_broken_urdf_inputs_name_the_file_and_problem(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match=r"mobility.urdf: not valid XML"):
        load_urdf_asset(_write_asset(tmp_path / "a", urdf="<robot><link></robot>"))
    with pytest.raises(UrdfError, match=r"mesh file .*lid.obj does not exist"):
        load_urdf_asset(_write_asset(tmp_path / "b", mesh=False))
    with pytest.raises(UrdfError, match=r"names link 'link_9', not in mobility.urdf"):
        load_urdf_asset(_write_asset(tmp_path / "c", parts={"base": "link_0", "lid": "link_9"}))
    with pytest.raises(UrdfError, match=r"semantics.txt: missing"):
        d = _write_asset(tmp_path / "d")
        (d / "semantics.txt").unlink()
        load_urdf_asset(d)
    with pytest.raises(UrdfError, match=r"must be the child of a revolute or prismatic joint"):
        load_urdf_asset(_write_asset(tmp_path / "e", parts={"lid": "link_1", "base": "link_0"}))
