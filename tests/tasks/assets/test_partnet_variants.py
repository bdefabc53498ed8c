"""The PartNet-Mobility importer on the format's variations (tasks.assets.partnet): joints that
open toward negative values, hinges without limits, parts split over fixed links, drawers hung
from the empty root or hidden behind a door, cabinets it must refuse, missing files. Synthetic
objects of partnet_fixture, edited the way other objects of the dataset differ; the dev objects
of ../shared/assets only where named (skipped when absent)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from harness.contract.geometry import rpy_matrix
from tasks.assets.partnet import infer_mapping
from tasks.assets.sizing import FREE_HINGE_OPENING
from tasks.assets.urdf import UrdfAsset, load_urdf_asset
from tasks.assets.urdf_tree import UrdfError, UrdfTree
from tasks.open_drawer import OpenDrawerEnv
from tests.tasks.assets.partnet_fixture import DEV_ASSETS, dev_objects, link_copy, write_cabinet, write_laptop
from tests.tasks.assets.test_partnet import FIVE_DRAWERS

pytestmark = pytest.mark.unit


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APELOOP_CACHE", str(tmp_path / "cache"))


def _edit(d: Path, change: Callable[[ET.Element], None]) -> Path:
    """``d`` with its URDF changed in place by ``change`` (on the ``<robot>`` element)."""
    robot = ET.parse(d / "mobility.urdf").getroot()
    change(robot)
    (d / "mobility.urdf").write_text(ET.tostring(robot, encoding="unicode"))
    return d


def _joint(robot: ET.Element, child: str) -> ET.Element:
    return next(j for j in robot.iter("joint") if j.find("child").get("link") == child)  # type: ignore[union-attr]


def _link(robot: ET.Element, name: str) -> ET.Element:
    return next(link for link in robot.iter("link") if link.get("name") == name)


def _flip(robot: ET.Element, child: str, lower: float, upper: float) -> None:
    """Negate ``child``'s joint axis and give it [lower, upper]: the same motion, other sign."""
    joint = _joint(robot, child)
    axis = joint.find("axis")
    assert axis is not None
    axis.set("xyz", " ".join(str(-float(v)) for v in str(axis.get("xyz")).split()))
    joint.find("limit").attrib.update(lower=str(lower), upper=str(upper))  # type: ignore[union-attr]


def _split(robot: ET.Element, link: str, new: str, moved: Callable[[ET.Element], bool]) -> None:
    """Move the geometry of ``link`` that ``moved`` picks into a new link fixed to it."""
    source, target = _link(robot, link), ET.SubElement(robot, "link", name=new)
    for elem in [e for e in source if e.tag in ("visual", "collision") and moved(e)]:
        source.remove(elem)
        target.append(elem)
    joint = ET.SubElement(robot, "joint", name=f"j_{new}", type="fixed")
    joint.extend([ET.Element("parent", link=link), ET.Element("child", link=new)])


def _loaded(d: Path) -> UrdfAsset:
    spec, _ = infer_mapping(d)
    (d / "apeloop.json").write_text(json.dumps(spec))
    return load_urdf_asset(d).at_scale(1.0)


def _same_parts(a: UrdfAsset, b: UrdfAsset) -> None:
    """The two assets have the same parts, boxes and closed poses, and open the same way."""
    assert a.part_names == b.part_names and a.part_links == b.part_links
    for p in a.part_names:
        np.testing.assert_allclose(a.extents[p], b.extents[p], atol=1e-6)
        np.testing.assert_allclose(a.closed_poses[p], b.closed_poses[p], atol=1e-6)
    for p in a.part_names[1:]:
        assert a.travel(p) == pytest.approx(b.travel(p), abs=1e-6)


def _same_handles(a: UrdfAsset, b: UrdfAsset) -> None:
    assert sorted(a.handles) == sorted(b.handles)
    for part, h in a.handles.items():
        for key in ("center", "axis", "normal", "length", "thickness", "clearance"):
            np.testing.assert_allclose(getattr(h, key), getattr(b.handles[part], key), atol=1e-6)


def _axis_in_root(asset: UrdfAsset, part: str) -> np.ndarray:
    """The joint axis of ``part`` in the root part's canonical frame, from the URDF the task loads."""
    tree = UrdfTree(asset.sim_urdf or asset.urdf)
    joint = tree.joints[asset.part_links[part]]
    root = asset.part_offsets[asset.part_names[0]]
    return root[:3, :3].T @ tree.pose(joint.parent)[:3, :3] @ joint.origin[:3, :3] @ joint.axis


@pytest.mark.parametrize("travel", [0.4, 0.2])  # 0.2: the drawer's centre stays over the carcass when open
def test_a_drawer_opening_toward_negative_values_is_reversed(tmp_path: Path, travel: float) -> None:
    plain = _loaded(write_cabinet(tmp_path / "plain", travel=travel))
    d = _edit(write_cabinet(tmp_path / "neg", travel=travel), lambda r: _flip(r, "link_2", -travel, 0.0))
    assert infer_mapping(d)[0]["reverse_joints"] == ["j_link_2"]
    flipped = _loaded(d)
    _same_parts(flipped, plain)
    assert flipped.joint_limits["drawer_1"] == pytest.approx((0.0, travel))  # 0 closed, growing as it opens
    np.testing.assert_allclose(_axis_in_root(flipped, "drawer_1"), [1, 0, 0], atol=1e-9)


@pytest.mark.parametrize("axis", ["-1 0 0", "1 0 0"])
def test_a_laptop_hinge_without_limits_closes_where_the_lid_lies_flat(tmp_path: Path, axis: str) -> None:
    lower, upper = (-np.pi / 2, 0.6) if axis == "-1 0 0" else (-0.6, np.pi / 2)
    plain = _loaded(write_laptop(tmp_path / "plain", lower=lower, upper=upper, axis=axis))

    def free(robot: ET.Element) -> None:
        joint = _joint(robot, "link_1")
        joint.set("type", "continuous")
        joint.remove(joint.find("limit"))  # type: ignore[arg-type]

    d = _edit(write_laptop(tmp_path / "free", axis=axis), free)
    spec, warnings = infer_mapping(d)
    lo, hi = spec["joint_limits"]["joint_1"]
    closed = -np.pi / 2 if axis == "-1 0 0" else np.pi / 2  # the fixture's lid stands at q = 0
    assert (lo if axis == "-1 0 0" else hi) == pytest.approx(closed, abs=1e-3)
    assert hi - lo == pytest.approx(FREE_HINGE_OPENING, abs=1e-6)
    assert spec["reverse_joints"] == ([] if axis == "-1 0 0" else ["joint_1"])
    assert any("no limits" in w for w in warnings)
    free_asset = _loaded(d)
    assert free_asset.joint_types["lid"] == "revolute" and free_asset.travel("lid") == pytest.approx(hi - lo)
    np.testing.assert_allclose(free_asset.closed_poses["lid"], plain.closed_poses["lid"], atol=1e-3)
    np.testing.assert_allclose(_axis_in_root(free_asset, "lid"), [0, -1, 0], atol=1e-9)  # opening lifts it


def test_a_part_split_over_fixed_links_is_one_part(tmp_path: Path) -> None:
    plain = _loaded(write_cabinet(tmp_path / "plain"))

    def split(robot: ET.Element) -> None:
        # link_3's handle is its own link; link_2's link is empty, its geometry on a fixed child.
        _split(robot, "link_3", "link_9", lambda e: str(e.get("name", "")).startswith("handle"))
        _split(robot, "link_2", "link_8", lambda e: True)

    d = _edit(write_cabinet(tmp_path / "split"), split)
    (d / "semantics.txt").write_text((d / "semantics.txt").read_text() + "link_9 static handle\nlink_8 static drawer\n")
    split_asset = _loaded(d)
    _same_parts(split_asset, plain)
    _same_handles(split_asset, plain)
    assert sorted(split_asset.handles) == ["drawer_0", "drawer_1", "drawer_2"]
    assert not {"link_8", "link_9"} & set(UrdfTree(split_asset.sim_urdf or split_asset.urdf).links)  # welded


def test_a_lid_whose_hinge_link_is_labelled_apart_from_its_screen_is_found(tmp_path: Path) -> None:
    plain = _loaded(write_laptop(tmp_path / "plain"))
    d = _edit(write_laptop(tmp_path / "shaft"), lambda r: _split(r, "link_1", "link_2", lambda e: True))
    (d / "semantics.txt").write_text("link_0 free laptop_base\nlink_1 hinge shaft\nlink_2 static screen\n")
    _same_parts(_loaded(d), plain)


def test_drawers_hung_from_the_empty_root_go_onto_the_body(tmp_path: Path) -> None:
    plain = _loaded(write_cabinet(tmp_path / "plain"))

    def on_base(robot: ET.Element) -> None:
        up = rpy_matrix(np.pi / 2, 0.0, -np.pi / 2)  # the fixture's upright joint under 'base'
        for link in ("link_1", "link_2", "link_3", "link_0"):
            joint = _joint(robot, link)
            joint.find("parent").set("link", "base")  # type: ignore[union-attr]
            origin = joint.find("origin")
            assert origin is not None
            xyz = up @ np.array([float(v) for v in str(origin.get("xyz")).split()])
            origin.attrib.update(xyz=" ".join(map(str, xyz)), rpy=f"{np.pi / 2} 0 {-np.pi / 2}")

    d = _edit(write_cabinet(tmp_path / "base"), on_base)
    assert infer_mapping(d)[0]["parts"]["body"] == "link_4"
    _same_parts(_loaded(d), plain)


def _hidden_drawer(robot: ET.Element, y: float = -0.3) -> None:
    """Give the door (link_0, over the lower half of the front) a drawer behind it."""
    drawer = ET.fromstring(ET.tostring(_link(robot, "link_1")))
    drawer.set("name", "link_5")
    robot.append(drawer)
    joint = ET.fromstring(ET.tostring(_joint(robot, "link_1")))
    joint.set("name", "j_link_5")
    joint.find("child").set("link", "link_5")  # type: ignore[union-attr]
    joint.find("origin").set("xyz", f"0 {y} -0.07")  # type: ignore[union-attr]  # its handle behind the door
    robot.append(joint)


def test_a_drawer_behind_a_closed_door_is_kept_closed_and_one_with_no_other_refused(tmp_path: Path) -> None:
    d = _edit(write_cabinet(tmp_path / "hidden"), _hidden_drawer)
    (d / "semantics.txt").write_text((d / "semantics.txt").read_text() + "link_5 slider drawer\n")
    spec, warnings = infer_mapping(d)
    assert "link_5" in spec["keep_closed"] and "link_5" not in spec["parts"].values()
    assert spec["parts"] == {"body": "link_4", "drawer_0": "link_3", "drawer_1": "link_2", "drawer_2": "link_1"}
    assert warnings == ["the drawer link_5 lies behind the closed door link_0: kept closed, not a part"]
    beside = _edit(write_cabinet(tmp_path / "beside"), lambda r: _hidden_drawer(r, y=0.7))  # above the door
    (beside / "semantics.txt").write_text((beside / "semantics.txt").read_text() + "link_5 slider drawer\n")
    assert "link_5" in infer_mapping(beside)[0]["parts"].values()
    only = write_cabinet(tmp_path / "only", drawers={"link_1": (0.0, -0.3, 11)})
    _edit(only, lambda r: _joint(r, "link_1").find("origin").set("xyz", "0 -0.3 -0.07"))  # type: ignore[union-attr]
    with pytest.raises(UrdfError, match=r"every drawer lies behind a closed door \(link_1 behind link_0\)"):
        infer_mapping(only)


def test_a_cabinet_of_doors_only_is_refused_saying_it_has_nothing_to_open(tmp_path: Path) -> None:
    d = write_cabinet(tmp_path / "doors", drawers={})
    with pytest.raises(UrdfError, match=r"semantics.txt: a drawer needs at least one prismatic link labelled "
                       r"drawer; this object has none, .*nothing to open; its movable links: link_0 \(hinge "
                       r"rotation_door, revolute\)"):  # fmt: skip
        infer_mapping(d)


@pytest.mark.parametrize(
    ("labels", "kept"),
    [
        ({"link_0": "hinge door", "link_4": "static cabinet_frame"}, ["link_0"]),
        ({"link_0": "slider sliding_door", "link_1": "slider drawer"}, ["link_0"]),
        ({"link_2": "hinge rotation_door"}, ["link_0", "link_2"]),  # a slide labelled a door is no drawer
    ],
)
def test_other_label_spellings_map_the_same(tmp_path: Path, labels: dict[str, str], kept: list[str]) -> None:
    d = write_cabinet(tmp_path / "cab")
    lines = [line.split(maxsplit=1) for line in (d / "semantics.txt").read_text().splitlines()]
    (d / "semantics.txt").write_text("".join(f"{k} {labels.get(k, v)}\n" for k, v in lines))
    spec, _ = infer_mapping(d)
    assert spec["parts"]["body"] == "link_4" and sorted(spec["keep_closed"]) == kept
    assert sorted(spec["parts"].values()) == sorted({"link_1", "link_2", "link_3", "link_4"} - set(kept))


def test_missing_meshes_are_refused_naming_them_and_the_fix(tmp_path: Path) -> None:
    def visual_elsewhere(robot: ET.Element) -> None:
        mesh = _link(robot, "link_1").find("visual/geometry/mesh")
        assert mesh is not None
        mesh.set("filename", "textured_objs/gone.obj")  # a visual only: its box is still known

    d = write_laptop(tmp_path / "lap")
    (d / "apeloop.json").write_text(json.dumps(infer_mapping(d)[0]))
    _edit(d, visual_elsewhere)
    with pytest.raises(UrdfError, match=r"mesh file .*textured_objs/gone.obj does not exist \(link link_1\); copy"):
        load_urdf_asset(d)
    with pytest.raises(UrdfError, match=r"gone.obj does not exist"):
        infer_mapping(d)


def test_handles_are_named_without_mobility_v2(tmp_path: Path) -> None:
    plain = _loaded(write_cabinet(tmp_path / "plain"))
    d = write_cabinet(tmp_path / "bare")
    (d / "mobility_v2.json").unlink()
    _same_handles(_loaded(d), plain)
    assert len(plain.handles) == 3


def test_too_many_drawers_are_refused_naming_the_links_to_hold_closed(tmp_path: Path) -> None:
    d = write_cabinet(tmp_path / "five", drawers=FIVE_DRAWERS)
    spec, _ = infer_mapping(d)
    (d / "apeloop.json").write_text(json.dumps(spec))
    fix = r"move the links of drawer_4 \(link_6\) from 'parts' to 'keep_closed' in its mapping file"
    with pytest.raises(UrdfError, match=r"cannot run it: a drawer has 1 to 4 movable part\(s\).*" + fix):
        OpenDrawerEnv.check_asset(d)
    spec["keep_closed"].append(spec["parts"].pop("drawer_4"))  # the fix, as the message says it
    del spec["joint_dynamics"]["drawer_4"], spec["handles"]["drawer_4"]
    (d / "apeloop.json").write_text(json.dumps(spec))
    OpenDrawerEnv.check_asset(d)


def test_a_drawer_without_a_range_is_refused_naming_the_limit(tmp_path: Path) -> None:
    d = _edit(write_cabinet(tmp_path / "cab"), lambda r: _joint(r, "link_1").remove(_joint(r, "link_1").find("limit")))  # type: ignore[arg-type]
    (d / "apeloop.json").write_text(json.dumps(infer_mapping(d)[0]))
    with pytest.raises(UrdfError, match=r"link 'link_1'\) cannot move: joint 'j_link_1' has limits \[0.000, 0.000\]"):
        OpenDrawerEnv.check_asset(d)


@pytest.mark.parametrize(
    ("limits", "message"),
    [
        ({"hinge_9": [0, 1]}, r"'joint_limits' names 'hinge_9', not in the URDF"),
        ({"joint_1": [1, 0]}, r"joint_limits of 'joint_1' need lower <= upper"),
        ({"joint_1": [0]}, r"joint_limits of 'joint_1' must be \[lower, upper\]"),
    ],
)
def test_malformed_joint_limits_name_the_joint(tmp_path: Path, limits: dict[str, list[float]], message: str) -> None:
    d = write_laptop(tmp_path / "lap")
    (d / "apeloop.json").write_text(json.dumps(infer_mapping(d)[0] | {"joint_limits": limits}))
    with pytest.raises(UrdfError, match=r"apeloop.json: " + message):
        load_urdf_asset(d)


@pytest.mark.skipif(not DEV_ASSETS.is_dir(), reason=f"no dev objects in {DEV_ASSETS}")
@pytest.mark.parametrize("missing", ["mobility_v2.json", "result.json"])
def test_dev_cabinet_handles_come_from_either_part_list(tmp_path: Path, missing: str) -> None:
    source = dev_objects("StorageFurniture")[0]
    full = link_copy(source, tmp_path / "full")
    part = link_copy(source, tmp_path / "part")
    (part / missing).unlink()
    assert infer_mapping(part)[0]["handles"] == infer_mapping(full)[0]["handles"] != {}
