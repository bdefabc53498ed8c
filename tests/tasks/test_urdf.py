"""Loading user URDF assets (tasks.assets.urdf) and checking them against a task, without a
simulator."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from harness.contract.geometry import rpy_matrix
from tasks.assets.partnet import import_asset
from tasks.assets.urdf import UrdfError, _origin, load_urdf_asset
from tasks.errors import TaskError
from tasks.open_drawer import OpenDrawerEnv
from tasks.open_laptop import OpenLaptopEnv
from tests.tasks.assets.partnet_fixture import write_cabinet
from tests.tasks.user_asset import URDF, write_asset

pytestmark = pytest.mark.unit


def _hand_rpy(r: float, p: float, y: float) -> np.ndarray:
    """The URDF rpy matrix written out, Rz(y) Ry(p) Rx(r), as tasks.assets.urdf had it."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def test_rpy_matrix_is_the_urdf_convention() -> None:
    rng = np.random.default_rng(0)
    angles = [(0.0, 0.0, 0.0), (np.pi / 2, 0.0, 0.0), (0.0, np.pi / 2, 0.0), (0.3, np.pi / 2, -0.7)]
    angles += [tuple(a) for a in rng.uniform(-np.pi, np.pi, size=(50, 3))]
    for r, p, y in angles:
        np.testing.assert_allclose(rpy_matrix(r, p, y), _hand_rpy(r, p, y), atol=1e-12, rtol=0)


def test_origin_reads_xyz_and_rpy() -> None:
    import xml.etree.ElementTree as ET

    elem = ET.fromstring('<collision><origin xyz="0.1 -0.2 0.3" rpy="0.4 -0.5 1.2"/></collision>')
    t = _origin(elem, "here")
    np.testing.assert_allclose(t[:3, :3], _hand_rpy(0.4, -0.5, 1.2), atol=1e-12)
    np.testing.assert_allclose(t[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(_origin(ET.fromstring("<visual/>"), "here"), np.eye(4))
    with pytest.raises(UrdfError, match="here origin rpy: expected 3 numbers"):
        _origin(ET.fromstring('<visual><origin rpy="1 2"/></visual>'), "here")


def test_urdf_asset_parts_and_boxes(tmp_path: Path) -> None:
    asset = load_urdf_asset(write_asset(tmp_path / "notebook"))
    assert asset.category == "laptop" and asset.instance_id == "urdf/notebook"
    assert asset.part_names == ("base", "lid") and asset.child_joints == {"lid": "hinge"}
    np.testing.assert_allclose(asset.extents["base"], [0.12, 0.16, 0.01], atol=1e-9)
    np.testing.assert_allclose(asset.extents["lid"], [0.115, 0.16, 0.004], atol=1e-9)
    np.testing.assert_allclose(asset.part_offsets["lid"][:3, 3], [0.115, 0, 0.004], atol=1e-9)


def test_a_rotated_collision_box_turns_its_bounds(tmp_path: Path) -> None:
    urdf = URDF.replace(
        '<origin xyz="0.01 0 0.02"/><geometry><box',
        '<origin xyz="0.01 0 0.02" rpy="0 0 1.5707963267948966"/><geometry><box',
        1,
    )
    asset = load_urdf_asset(write_asset(tmp_path / "turned", urdf=urdf))
    np.testing.assert_allclose(asset.extents["base"], [0.16, 0.12, 0.01], atol=1e-9)


def test_broken_urdf_inputs_name_the_file_and_problem(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match=r"mobility.urdf: not valid XML"):
        load_urdf_asset(write_asset(tmp_path / "a", urdf="<robot><link></robot>"))
    with pytest.raises(UrdfError, match=r"mesh file .*lid.obj does not exist"):
        load_urdf_asset(write_asset(tmp_path / "b", mesh=False))
    with pytest.raises(UrdfError, match=r"names link 'link_9', not in mobility.urdf"):
        load_urdf_asset(write_asset(tmp_path / "c", parts={"base": "link_0", "lid": "link_9"}))
    with pytest.raises(UrdfError, match=r"semantics.txt: missing"):
        d = write_asset(tmp_path / "d")
        (d / "semantics.txt").unlink()
        load_urdf_asset(d)
    with pytest.raises(UrdfError, match=r"must be the child of a revolute or prismatic joint"):
        load_urdf_asset(write_asset(tmp_path / "e", parts={"lid": "link_1", "base": "link_0"}))


def test_check_asset_accepts_a_fitting_asset(tmp_path: Path) -> None:
    OpenLaptopEnv.check_asset(str(write_asset(tmp_path / "notebook")))
    cabinet = write_cabinet(tmp_path / "cabinet")  # the drawer category needs three drawers
    import_asset(cabinet)
    OpenDrawerEnv.check_asset(cabinet)


def test_check_asset_refuses_a_broken_asset_naming_the_file(tmp_path: Path) -> None:
    broken = write_asset(tmp_path / "broken", urdf="<robot><link></robot>")
    with pytest.raises(TaskError) as info:
        OpenLaptopEnv.check_asset(str(broken))
    assert isinstance(info.value, UrdfError)
    message = str(info.value)
    assert str(broken / "mobility.urdf") in message and "not valid XML" in message and "\n" not in message
    with pytest.raises(TaskError, match=r"nowhere: no such directory"):
        OpenLaptopEnv.check_asset(str(tmp_path / "nowhere"))


def test_check_asset_refuses_another_category(tmp_path: Path) -> None:
    d = write_asset(tmp_path / "notebook")
    with pytest.raises(
        UrdfError, match=rf"^{re.escape(str(d))}: the asset is a 'laptop' .*OpenDrawer-v2 needs a 'drawer'$"
    ):
        OpenDrawerEnv.check_asset(str(d))
