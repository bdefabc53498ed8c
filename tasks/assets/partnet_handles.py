"""Handles of an imported PartNet-Mobility object (:mod:`tasks.assets.partnet`), measured from
the meshes the dataset names ``handle``: in ``mobility_v2.json``'s part lists or ``result.json``'s
part tree (either will do), visuals named ``handle-<id>``, or a link fixed to the part whose
``semantics.txt`` label names a handle (PartNet-Mobility may make the handle its own link)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from tasks.assets.partnet_geometry import Elements, mesh_name, part_points, points
from tasks.assets.spec import FloatArray, Handle
from tasks.assets.urdf import UrdfAsset
from tasks.assets.urdf_tree import UrdfError, UrdfTree


def handle_ids(d: Path) -> dict[int, set[str]]:
    """The parts named ``handle`` (``mobility_v2.json``'s part lists, ``result.json``'s part tree):
    id -> their mesh files (from ``result.json``, for URDFs whose visuals carry no
    ``handle-<id>`` name); {} without either file."""
    path, result = d / "mobility_v2.json", d / "result.json"
    ids: set[int] = set()
    if path.is_file():
        try:
            entries = json.loads(path.read_text())
            ids = {int(p["id"]) for e in entries for p in e.get("parts", []) if p.get("name") == "handle"}
        except (json.JSONDecodeError, TypeError, KeyError, ValueError, AttributeError) as exc:
            raise UrdfError(f"{path}: not a PartNet-Mobility part list: {exc}") from exc
    meshes: dict[int, set[str]] = {i: set() for i in ids}

    def walk(node: Any, owner: int | None) -> None:
        pid = node.get("id")
        if node.get("name") == "handle" and isinstance(pid, int):
            meshes.setdefault(pid, set())
        owner = pid if pid in meshes else owner
        if owner is not None:
            meshes[owner].update(f"textured_objs/{o}.obj" for o in node.get("objs", []))
        for child in node.get("children", []):
            walk(child, owner)

    if result.is_file():
        try:
            for node in json.loads(result.read_text()):
                walk(node, None)
        except (json.JSONDecodeError, TypeError, AttributeError) as exc:
            raise UrdfError(f"{result}: not a PartNet part tree: {exc}") from exc
    return meshes


def handle_from_points(part: str, handle: FloatArray, rest: FloatArray, half: FloatArray) -> Handle:
    """A :class:`Handle` from its mesh points and the part's other points, all in the part frame.

    The normal is the box face the handle reaches (the front, +x, when it does); the axis is the
    handle's longer side across it; thickness its size along the third axis; clearance its
    protrusion beyond the rest of the part less that thickness (a bar on posts has the posts'
    length; a knob or a flush grip about none); the centre is the bar's middle.
    """
    reach = np.stack([handle.max(axis=0), -handle.min(axis=0)])  # (sign, axis) how far it reaches
    gaps = np.stack([half, half]) - reach
    touching = gaps <= np.maximum(0.002, 0.02 * np.stack([half, half]))
    sign, k = (0, 0) if touching[0, 0] else np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    s = 1.0 if sign == 0 else -1.0
    others = [i for i in range(3) if i != k]
    size = handle.max(axis=0) - handle.min(axis=0)
    a, t = (others[0], others[1]) if size[others[0]] >= size[others[1]] else (others[1], others[0])
    panel = float((s * rest[:, k]).max()) if len(rest) else float(reach[sign, k] - size[k])
    protrusion = max(0.0, float(reach[sign, k]) - panel)
    depth = min(float(size[t]), protrusion) if protrusion > 0 else float(size[k])
    centre = (handle.max(axis=0) + handle.min(axis=0)) / 2
    centre[k] = s * (float(reach[sign, k]) - depth / 2)
    return Handle(
        part,
        centre,
        np.eye(3)[a],
        s * np.eye(3)[k],
        float(size[a]),
        float(size[t]),
        max(0.0, protrusion - float(size[t])),
    )


def handle_groups(
    tree: UrdfTree, link: str, ids: dict[int, set[str]], semantics: dict[str, tuple[str, str]]
) -> dict[object, Elements]:
    """The visuals of each handle on ``link``'s rigid piece (by handle id, or by the link that is
    a handle of its own), each with its pose in ``link``'s frame; {} for a part without one."""
    groups: dict[object, Elements] = {}
    for name, t in tree.fixed_group(link):
        own = "handle" in semantics.get(name, ("", ""))[1]  # a handle that is its own link
        for elem in tree.links[name].findall("visual"):
            label, _, pid = str(elem.get("name", "")).rpartition("-")
            owner = [i for i, files in ids.items() if mesh_name(elem) in files]
            key: object = int(pid) if label == "handle" and pid.isdigit() else owner[0] if owner else None
            if key is None and own:
                key = name
            if key is not None:
                groups.setdefault(key, []).append((elem, t))
    return groups


def handles(
    tree: UrdfTree, d: Path, asset: UrdfAsset, ids: dict[int, set[str]], semantics: dict[str, tuple[str, str]]
) -> dict[str, Handle]:
    """Each target part's handle, in its part frame (several: the one nearest its face's middle)."""
    out: dict[str, Handle] = {}
    for part in asset.part_names[1:]:
        link, off = asset.part_links[part], asset.part_offsets[part]
        groups = handle_groups(tree, link, ids, semantics)
        if not groups:
            continue
        handle_meshes = frozenset(mesh_name(e) for items in groups.values() for e, _ in items)
        rest = (part_points(tree, d, link, handle_meshes) - off[:3, 3]) @ off[:3, :3]
        found = []
        for items in groups.values():
            local = (points(tree, d, items) - off[:3, 3]) @ off[:3, :3]
            found.append(handle_from_points(part, local, rest, asset.extents[part]))
        # Several handles on one part: take the one nearest the middle of the face it is on.
        out[part] = min(found, key=lambda h: float(np.linalg.norm(h.center - h.normal * (h.normal @ h.center))))
    return out
