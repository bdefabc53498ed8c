"""Bring-your-own articulated objects: PartNet-Mobility style URDF directories.

A directory holds ``mobility.urdf``, ``semantics.txt`` (one line per link: ``link_name
joint_type label``) and the meshes the URDF names, plus a mapping file (``apeloop.json`` in the
directory unless another path is given)::

    {
      "category": "drawer",
      "parts": {"body": "link_0", "drawer_0": "link_1"},        # the root part first
      "canonical_rotation": {"link_0": [[1,0,0],[0,1,0],[0,0,1]]}, # optional, per link:
                                                                # columns = canonical x, y, z
                                                                # expressed in the link frame
      "handles": {"drawer_0": {"center": [0.2, 0, 0], "axis": [0, 1, 0], "normal": [1, 0, 0],
                               "length": 0.1, "thickness": 0.02, "clearance": 0.04}}
    }

Every part's amodal box is the axis-aligned bounds, in canonical axes, of its link's collision
geometry (boxes, cylinders, spheres and mesh vertices); handle coordinates are in that part
frame. Each child part must hang from the root part's link on a revolute or prismatic joint;
the joint's lower limit is the closed state.
"""

from __future__ import annotations

import dataclasses
import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from harness.contract.geometry import make_pose, rpy_matrix
from tasks.assets.spec import FloatArray, Handle
from tasks.errors import TaskError

MAPPING_FILE = "apeloop.json"


class UrdfError(TaskError):
    """A user asset cannot be loaded; the message names the file and the problem."""


def _floats(text: str | None, n: int, where: str) -> FloatArray:
    try:
        values = np.array([float(x) for x in (text or "").split()], dtype=np.float64)
    except ValueError as exc:
        raise UrdfError(f"{where}: not numbers: {text!r}") from exc
    if values.shape != (n,):
        raise UrdfError(f"{where}: expected {n} numbers, got {text!r}")
    return values


def _origin(elem: ET.Element, where: str) -> FloatArray:
    o = elem.find("origin")
    if o is None:
        return np.eye(4)
    xyz = _floats(o.get("xyz", "0 0 0"), 3, f"{where} origin xyz")
    roll, pitch, yaw = _floats(o.get("rpy", "0 0 0"), 3, f"{where} origin rpy")
    return make_pose(rpy_matrix(roll, pitch, yaw), xyz)


def _mesh_vertices(path: Path, scale: FloatArray, where: str) -> FloatArray:
    import trimesh

    if not path.is_file():
        raise UrdfError(f"{where}: mesh file {path} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as exc:
        raise UrdfError(f"{where}: cannot read mesh {path}: {exc}") from exc
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if len(vertices) == 0:
        raise UrdfError(f"{where}: mesh {path} has no vertices")
    return vertices * scale


def _geometry_points(geom: ET.Element, base_dir: Path, where: str) -> FloatArray:
    """Points whose bounds equal the geometry's bounds, in the geometry's own frame."""
    child = next(iter(geom), None)
    if child is None:
        raise UrdfError(f"{where}: empty <geometry>")
    if child.tag == "box":
        h = _floats(child.get("size"), 3, f"{where} box size") / 2
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    if child.tag == "cylinder":
        r, length = float(child.get("radius", "nan")), float(child.get("length", "nan"))
        return np.array([[sx * r, sy * r, sz * length / 2] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    if child.tag == "sphere":
        r = float(child.get("radius", "nan"))
        return np.array([[sx * r, sy * r, sz * r] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    if child.tag == "mesh":
        name = child.get("filename")
        if not name:
            raise UrdfError(f"{where}: <mesh> without filename")
        scale = _floats(child.get("scale", "1 1 1"), 3, f"{where} mesh scale")
        return _mesh_vertices(base_dir / name.removeprefix("package://"), scale, where)
    raise UrdfError(f"{where}: unsupported geometry <{child.tag}>")


@dataclasses.dataclass(frozen=True)
class UrdfAsset:
    """A user object loaded from a URDF directory; implements :class:`tasks.assets.asset.Asset`."""

    category: str
    instance_id: str
    urdf: Path
    part_names: tuple[str, ...]
    part_links: dict[str, str]
    part_offsets: dict[str, FloatArray]
    extents: dict[str, FloatArray]
    child_joints: dict[str, str]
    handles: dict[str, Handle]

    def build(self, scene: Any, name: str) -> Any:
        """Load the URDF into a ManiSkill scene as a fixed-root articulation."""
        import sapien

        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        loader.name = name
        try:
            builder = loader.parse(str(self.urdf))["articulation_builders"][0]
        except Exception as exc:
            raise UrdfError(f"{self.urdf}: SAPIEN cannot load it: {exc}") from exc
        builder.initial_pose = sapien.Pose(p=[0.0, 0.0, 1.0])
        return builder.build(name=name)


def load_urdf_asset(directory: str | os.PathLike[str], mapping: str | os.PathLike[str] | None = None) -> UrdfAsset:
    """Read and validate a user asset; see the module docstring for the layout.

    Raises:
        UrdfError: a missing or malformed file, a missing mesh, an unknown link or part, a
            child that does not hang from the root on a revolute or prismatic joint.
    """
    d = Path(directory)
    urdf = d / "mobility.urdf"
    semantics = d / "semantics.txt"
    map_path = Path(mapping) if mapping is not None else d / MAPPING_FILE
    for f in (urdf, semantics, map_path):
        if not f.is_file():
            raise UrdfError(f"{f}: missing (a user asset needs mobility.urdf, semantics.txt and a mapping file)")
    try:
        root = ET.parse(urdf).getroot()
    except ET.ParseError as exc:
        raise UrdfError(f"{urdf}: not valid XML: {exc}") from exc
    try:
        spec = json.loads(map_path.read_text())
    except json.JSONDecodeError as exc:
        raise UrdfError(f"{map_path}: not valid JSON: {exc}") from exc
    unknown = set(spec) - {"category", "parts", "canonical_rotation", "handles"}
    if unknown:
        raise UrdfError(f"{map_path}: unknown keys {sorted(unknown)}")
    if "category" not in spec or "parts" not in spec or not spec["parts"]:
        raise UrdfError(f"{map_path}: needs 'category' and a non-empty 'parts' mapping")
    links = {str(link.get("name")): link for link in root.findall("link")}
    joints = {c.get("link"): j for j in root.findall("joint") if (c := j.find("child")) is not None}
    semantic_links = {line.split()[0] for line in semantics.read_text().splitlines() if line.strip()}
    part_links: dict[str, str] = dict(spec["parts"])
    for part, link in part_links.items():
        if link not in links:
            raise UrdfError(
                f"{map_path}: part {part!r} names link {link!r}, not in {urdf.name} (links: {sorted(links)})"
            )
    names = tuple(part_links)
    root_link = part_links[names[0]]
    child_joints: dict[str, str] = {}
    for part in names[1:]:
        link = part_links[part]
        if link not in semantic_links:
            raise UrdfError(f"{semantics}: link {link!r} of part {part!r} is not listed")
        joint = joints.get(link)
        if joint is None or joint.get("type") not in ("revolute", "prismatic"):
            raise UrdfError(
                f"{urdf}: link {link!r} of part {part!r} must be the child of a revolute or prismatic joint"
            )
        parent = joint.find("parent")
        if parent is None or parent.get("link") != root_link:
            raise UrdfError(
                f"{urdf}: joint {joint.get('name')!r} of part {part!r} must hang from the root link {root_link!r}"
            )
        child_joints[part] = str(joint.get("name"))
    rotations = spec.get("canonical_rotation", {})
    offsets: dict[str, FloatArray] = {}
    extents: dict[str, FloatArray] = {}
    for part, link in part_links.items():
        pts = []
        for col in links[link].findall("collision"):
            where = f"{urdf}: link {link!r} collision"
            geom = col.find("geometry")
            if geom is None:
                raise UrdfError(f"{where}: no <geometry>")
            local = _geometry_points(geom, d, where)
            t = _origin(col, where)
            pts.append(local @ t[:3, :3].T + t[:3, 3])
        if not pts:
            raise UrdfError(f"{urdf}: link {link!r} of part {part!r} has no collision geometry")
        rot = np.asarray(rotations.get(link, np.eye(3)), dtype=np.float64)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
            raise UrdfError(f"{map_path}: canonical_rotation of {link!r} is not a rotation matrix")
        canon = np.concatenate(pts) @ rot  # (N, 3) in canonical axes
        lo, hi = canon.min(axis=0), canon.max(axis=0)
        half = np.maximum((hi - lo) / 2, 1e-4)
        offsets[part] = make_pose(rot, rot @ ((lo + hi) / 2))
        extents[part] = half
    handles: dict[str, Handle] = {}
    for part, h in spec.get("handles", {}).items():
        if part not in names[1:]:
            raise UrdfError(f"{map_path}: handle for unknown child part {part!r}; children are {list(names[1:])}")
        try:
            handles[part] = Handle(
                part,
                np.asarray(h["center"], float),
                np.asarray(h["axis"], float),
                np.asarray(h["normal"], float),
                float(h["length"]),
                float(h["thickness"]),
                float(h.get("clearance", 0.0)),
            )
        except KeyError as exc:
            raise UrdfError(f"{map_path}: handle of {part!r} lacks {exc}") from exc
    return UrdfAsset(
        category=str(spec["category"]),
        instance_id=f"urdf/{d.name}",
        urdf=urdf,
        part_names=names,
        part_links=part_links,
        part_offsets=offsets,
        extents=extents,
        child_joints=child_joints,
        handles=handles,
    )
