"""Import a PartNet-Mobility object as the dataset ships it (``apeloop asset import DIR``).

:func:`infer_mapping` reads ``meta.json``, ``semantics.txt``, ``mobility_v2.json`` and
``mobility.urdf`` and writes no matrix by hand: it infers the mapping that
:mod:`tasks.assets.urdf` loads. The rules, for any object of the format:

- **Category**: ``meta.json``'s ``model_cat`` through :data:`MODEL_CATEGORIES` (``Laptop`` ->
  laptop, ``StorageFurniture`` -> drawer), or the caller's override.
- **Target parts**: laptop: the one revolute link whose ``semantics.txt`` label names a screen
  (:data:`TARGET_LABELS`); drawer: every prismatic link labelled ``drawer``.
- **Root part**: the link the targets hang from, climbed up through fixed joints to the
  topmost link that has geometry (``free laptop_base``, ``heavy furniture_body``).
- **Kept closed**: every other movable link (doors, a second screen...): welded to its parent
  at its closed state, so it counts as the part it hangs from.
- **Closed state**: of each target and kept-closed joint, the limit at which its link lies
  nearest the root body's horizontal footprint (a closed lid lies on the base, a closed
  drawer inside the carcass, an open one out of it); a joint closed at its upper limit is
  listed in ``reverse_joints``.
- **Up**: the URDF root frame's z (PartNet-Mobility's meshes are y-up; the fixed joint under the
  empty ``base`` link turns them upright). **Front** (canonical x): drawer: the direction the
  drawers open; laptop: from the hinge towards the base's centre, across the hinge axis (the
  hinge then runs along the base's back edge, its axis canonical -y). Every part's axes are
  these at the closed state, as the procedural assets' are.
- **Drawer order**: top to bottom, then left to right as seen from the front (ascending
  canonical y); drawers whose centres lie within half a drawer's height form one row.
- **Scale**: a range that makes the object as large as real ones (:mod:`tasks.assets.sizing`).
- **Joint dynamics**: :data:`~tasks.assets.sizing.JOINT_DYNAMICS` for every target (the dataset's joints have none).
- **Handles**: a target's visuals named ``handle-<id>`` where ``mobility_v2.json`` calls part
  ``<id>`` a handle; see :func:`handle_from_points`.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from tasks.assets.sizing import JOINT_DYNAMICS, SIZES, scale_range
from tasks.assets.spec import FloatArray, Handle
from tasks.assets.urdf import MAPPING_FILE, UrdfAsset, UrdfError, asset_from_spec
from tasks.assets.urdf_tree import Joint, UrdfTree, _geometry_points, _origin
from tasks.errors import TaskError

MODEL_CATEGORIES: dict[str, str] = {"Laptop": "laptop", "StorageFurniture": "drawer"}
"""``meta.json`` ``model_cat`` -> apeloop category."""
TARGET_LABELS: dict[str, tuple[str, ...]] = {"laptop": ("screen", "lid", "display"), "drawer": ("drawer",)}
TARGET_JOINTS: dict[str, str] = {"laptop": "revolute", "drawer": "prismatic"}
ROOT_PART: dict[str, str] = {"laptop": "base", "drawer": "body"}


def read_semantics(path: Path) -> dict[str, tuple[str, str]]:
    """``semantics.txt``: link -> (joint word, label), e.g. ``link_1 -> ('hinge', 'screen')``."""
    if not path.is_file():
        raise UrdfError(f"{path}: missing (a PartNet-Mobility object has semantics.txt)")
    out: dict[str, tuple[str, str]] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        words = line.split()
        if not words:
            continue
        if len(words) != 3:
            raise UrdfError(f"{path}: line {n} must be 'link joint_type label', got {line!r}")
        out[words[0]] = (words[1], words[2])
    return out


def handle_ids(d: Path) -> dict[int, set[str]]:
    """The parts ``mobility_v2.json`` names ``handle``: id -> their mesh files (from
    ``result.json``, for URDFs whose visuals carry no ``handle-<id>`` name); {} without it."""
    path, result = d / "mobility_v2.json", d / "result.json"
    if not path.is_file():
        return {}
    try:
        entries = json.loads(path.read_text())
        ids = {int(p["id"]) for e in entries for p in e.get("parts", []) if p.get("name") == "handle"}
    except (json.JSONDecodeError, TypeError, KeyError, ValueError, AttributeError) as exc:
        raise UrdfError(f"{path}: not a PartNet-Mobility part list: {exc}") from exc
    meshes: dict[int, set[str]] = {i: set() for i in ids}

    def walk(node: Any, owner: int | None) -> None:
        owner = node.get("id") if node.get("id") in ids else owner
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


def read_category(d: Path, category: str | None) -> str:
    """The apeloop category: ``category`` if given, else from ``meta.json``'s ``model_cat``."""
    accepted = ", ".join(f"{k} ({v})" for k, v in MODEL_CATEGORIES.items())
    if category is not None:
        if category not in SIZES:
            raise TaskError(f"unknown category {category!r}; accepted: {', '.join(sorted(SIZES))}")
        return category
    meta = d / "meta.json"
    try:
        model_cat = json.loads(meta.read_text())["model_cat"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UrdfError(f"{meta}: cannot read model_cat ({exc}); pass --category ({', '.join(SIZES)})") from exc
    if model_cat not in MODEL_CATEGORIES:
        raise UrdfError(
            f"{meta}: model_cat {model_cat!r} is not a category apeloop imports; accepted: {accepted} "
            "(or pass --category to treat it as one)"
        )
    return MODEL_CATEGORIES[model_cat]


def _points(tree: UrdfTree, d: Path, link: str, elems: list[Any]) -> FloatArray:
    """(N, 3) points of some of ``link``'s geometry elements, in its frame."""
    pts = [np.zeros((0, 3))]
    for elem in elems:
        if (geom := elem.find("geometry")) is not None:
            where = f"{tree.path}: link {link!r} {elem.tag}"
            t = _origin(elem, where)
            pts.append(_geometry_points(geom, d, where) @ t[:3, :3].T + t[:3, 3])
    return np.concatenate(pts)


def _mesh_name(elem: Any) -> str:
    mesh = elem.find("geometry/mesh")
    return str(mesh.get("filename", "")) if mesh is not None else ""


def _link_points(tree: UrdfTree, d: Path, link: str, leave_out: frozenset[str] = frozenset()) -> FloatArray:
    """(N, 3) points of ``link``'s collision geometry (but meshes in ``leave_out``), its frame."""
    return _points(tree, d, link, [e for e in tree.links[link].findall("collision") if _mesh_name(e) not in leave_out])


def _in_root(tree: UrdfTree, link: str, pts: FloatArray, q: dict[str, float] | None = None) -> FloatArray:
    t = tree.pose(link, q)
    return pts @ t[:3, :3].T + t[:3, 3]


def _closed_at_upper(tree: UrdfTree, joint: Joint, pts: FloatArray, body: FloatArray) -> bool:
    """Whether ``joint``'s link lies nearer the body's horizontal footprint at its upper limit."""
    lo, hi = body[:, :2].min(axis=0), body[:, :2].max(axis=0)

    def distance(q: float) -> float:
        p = _in_root(tree, joint.child, pts, {joint.name: q})[:, :2]
        centre = (p.min(axis=0) + p.max(axis=0)) / 2
        return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - centre, centre - hi))))

    return distance(joint.limits[1]) < distance(joint.limits[0]) - 1e-6


def _world_axis(tree: UrdfTree, joint: Joint) -> tuple[FloatArray, FloatArray]:
    """(pivot, unit axis) of ``joint`` in the URDF root frame, parent closed."""
    t = tree.pose(joint.parent) @ joint.origin
    return t[:3, 3], t[:3, :3] @ joint.axis


def _front(category: str, tree: UrdfTree, targets: list[Joint], reversed_: set[str], body: FloatArray) -> FloatArray:
    """Canonical x in the URDF root frame: where the drawers open, or from the hinge to the base."""
    up = np.array([0.0, 0.0, 1.0])
    if category == "laptop":
        pivot, axis = _world_axis(tree, targets[0])
        if abs(axis @ up) > 0.5:
            raise UrdfError(f"{tree.path}: the hinge {targets[0].name!r} is not horizontal (axis {axis.round(3)})")
        x = (body.min(axis=0) + body.max(axis=0)) / 2 - pivot
        x = x - up * (x @ up)
        x = x - axis * (x @ axis) / (axis @ axis)
    else:
        dirs = []
        for joint in targets:
            a = _world_axis(tree, joint)[1] * (-1.0 if joint.name in reversed_ else 1.0)
            a = a - up * (a @ up)
            dirs.append(a / max(float(np.linalg.norm(a)), 1e-12))
        x = np.mean(dirs, axis=0)
        if any(float(a @ x) < np.cos(np.deg2rad(20)) * np.linalg.norm(x) for a in dirs):
            raise UrdfError(f"{tree.path}: the drawers slide in different directions; cannot tell the front")
    if np.linalg.norm(x) < 1e-6:
        raise UrdfError(f"{tree.path}: cannot tell the object's front from its geometry")
    x = x / np.linalg.norm(x)
    return np.where(np.abs(x) < 1e-9, 0.0, x)


def _drawer_order(asset: UrdfAsset) -> list[str]:
    """The temporary drawer part names, top to bottom, then left to right (ascending y)."""
    names = list(asset.part_names[1:])
    z = {n: float(asset.closed_poses[n][2, 3]) for n in names}
    rows: list[list[str]] = []
    for n in sorted(names, key=lambda n: -z[n]):
        if rows and z[rows[-1][0]] - z[n] < min(asset.extents[m][2] for m in (rows[-1][0], n)):  # half a height
            rows[-1].append(n)
        else:
            rows.append([n])
    return [n for row in rows for n in sorted(row, key=lambda n: float(asset.closed_poses[n][1, 3]))]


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


def _handles(tree: UrdfTree, d: Path, asset: UrdfAsset, ids: dict[int, set[str]]) -> dict[str, Handle]:
    out: dict[str, Handle] = {}
    for part in asset.part_names[1:]:
        link, off = asset.part_links[part], asset.part_offsets[part]
        groups: dict[int, list[Any]] = {}
        for elem in tree.links[link].findall("visual"):
            label, _, pid = str(elem.get("name", "")).rpartition("-")
            owner = [i for i, files in ids.items() if _mesh_name(elem) in files]
            if label == "handle" and pid.isdigit() and int(pid) in ids:
                groups.setdefault(int(pid), []).append(elem)
            elif owner:
                groups.setdefault(owner[0], []).append(elem)
        if not groups:
            continue
        handle_meshes = frozenset(_mesh_name(e) for elems in groups.values() for e in elems)
        rest = (_link_points(tree, d, link, handle_meshes) - off[:3, 3]) @ off[:3, :3]
        found = []
        for elems in groups.values():
            local = (_points(tree, d, link, elems) - off[:3, 3]) @ off[:3, :3]
            found.append(handle_from_points(part, local, rest, asset.extents[part]))
        # Several handles on one part: take the one nearest the middle of the face it is on.
        out[part] = min(found, key=lambda h: float(np.linalg.norm(h.center - h.normal * (h.normal @ h.center))))
    return out


def infer_mapping(directory: str | Path, category: str | None = None) -> tuple[dict[str, Any], list[str]]:
    """The mapping of a PartNet-Mobility object, by the rules of the module docstring.

    Args:
        directory: The object's directory, as the dataset ships it.
        category: ``laptop`` or ``drawer``; default: from ``meta.json``.

    Returns:
        The mapping (JSON-able, for ``apeloop.json``) and warnings (things that look wrong).

    Raises:
        UrdfError: a missing or malformed file, an unknown category, no target part.
        TaskError: an unknown ``category`` override.
    """
    d = Path(directory)
    cat = read_category(d, category)
    tree = UrdfTree(d / "mobility.urdf")
    semantics = read_semantics(d / "semantics.txt")
    kind, labels = TARGET_JOINTS[cat], TARGET_LABELS[cat]
    movable = [j for j in tree.joints.values() if j.type in ("revolute", "prismatic", "continuous")]
    targets = [j for j in movable if j.type == kind and any(w in semantics.get(j.child, ("", ""))[1] for w in labels)]
    if not targets or (cat == "laptop" and len(targets) > 1):
        found = {j.child: semantics.get(j.child) for j in movable}
        raise UrdfError(
            f"{d / 'semantics.txt'}: a {cat} needs {'one' if cat == 'laptop' else 'at least one'} {kind} link "
            f"labelled {' or '.join(labels)}; movable links: {found}"
        )
    roots = set()
    for joint in targets:
        link = joint.parent
        while link in tree.joints and tree.joints[link].type == "fixed" and tree.has_geometry(tree.joints[link].parent):
            link = tree.joints[link].parent
        roots.add(link)
    if len(roots) != 1:
        raise UrdfError(f"{tree.path}: the target parts hang from different bodies {sorted(roots)}")
    root = roots.pop()
    body = _in_root(tree, root, _link_points(tree, d, root))
    if len(body) == 0:
        raise UrdfError(f"{tree.path}: the root link {root!r} has no collision geometry")
    closed = [j for j in movable if j not in targets]
    reversed_ = {
        j.name
        for j in (*targets, *closed)
        if j.type != "continuous" and _closed_at_upper(tree, j, _link_points(tree, d, j.child), body)
    }
    front = _front(cat, tree, targets, reversed_, body)
    spec: dict[str, Any] = {
        "category": cat,
        "parts": {ROOT_PART[cat]: root, **{f"part_{i}": j.child for i, j in enumerate(targets)}},
        "orientation": {"up": [0.0, 0.0, 1.0], "front": [round(float(v), 6) for v in front]},
        "reverse_joints": sorted(reversed_),
        "keep_closed": [j.child for j in closed],
    }
    asset = asset_from_spec(d, spec, d / MAPPING_FILE)
    order = [ROOT_PART[cat], *_drawer_order(asset)] if cat == "drawer" else list(asset.part_names)
    child_names = ["lid"] if cat == "laptop" else [f"drawer_{i}" for i in range(len(order) - 1)]
    rename = dict(zip(order, [ROOT_PART[cat], *child_names], strict=True))
    spec["parts"] = {rename[p]: asset.part_links[p] for p in order}
    asset = asset_from_spec(d, spec, d / MAPPING_FILE)
    warnings = []
    half = asset.extents[asset.part_names[0]]
    if cat == "laptop" and int(np.argmin(half)) != 2:
        warnings.append(f"the base is not thinnest along up (half sizes {half.round(3).tolist()}): is it upright?")
    if cat == "laptop" and int(np.argmin(asset.extents["lid"])) != 2:
        warnings.append("the lid does not lie flat at its closed limit: is the hinge's range the dataset's?")
    measure, axis, (lo, hi) = SIZES[cat]
    raw = 2 * float(half[axis])
    tops = [float(half[2] + asset.closed_poses[p][2, 3]) for p in asset.part_names[1:]]
    (s_lo, s_hi), reach_note = scale_range(cat, raw, max(tops))
    spec["scale"] = [float(f"{s_lo:.4g}"), float(f"{s_hi:.4g}")]
    spec["joint_dynamics"] = {p: dict(JOINT_DYNAMICS[cat]) for p in asset.part_names[1:]}
    spec["handles"] = {
        p: {
            "center": h.center.round(5).tolist(),
            "axis": h.axis.tolist(),
            "normal": h.normal.tolist(),
            "length": round(h.length, 5),
            "thickness": round(h.thickness, 5),
            "clearance": round(h.clearance, 5),
        }
        for p, h in _handles(tree, d, asset, handle_ids(d)).items()
    }
    try:
        model_cat = json.loads((d / "meta.json").read_text()).get("model_cat")
    except (OSError, ValueError, AttributeError):
        model_cat = None  # the category came from the caller
    spec["about"] = {
        "imported_by": "apeloop asset import",
        "source": "PartNet-Mobility",
        "id": d.name,
        "model_cat": model_cat,
        "labels": {link: " ".join(semantics.get(link, ("?", "?"))) for link in tree.links if link in semantics},
        "scale_from": f"{measure} {raw:.4g} in the URDF; real ones {lo:.2f}-{hi:.2f} m{reach_note}",
    }
    return spec, warnings


def import_asset(
    directory: str | Path, category: str | None = None, out: str | Path | None = None, force: bool = False
) -> tuple[Path, dict[str, Any], list[str]]:
    """Infer the mapping (:func:`infer_mapping`) and write it.

    Args:
        directory: The object's directory.
        category: Category override.
        out: Where to write the mapping; default ``directory/apeloop.json``.
        force: Overwrite an existing mapping.

    Returns:
        The mapping's path, the mapping and the warnings.

    Raises:
        TaskError: the mapping exists and ``force`` is not set, or inference failed.
    """
    path = Path(out) if out is not None else Path(directory) / MAPPING_FILE
    if path.exists() and not force:
        raise TaskError(f"{path}: a mapping is already there; pass --force to overwrite it")
    spec, warnings = infer_mapping(directory, category)
    text = json.dumps(spec, indent=2)
    # Lists of numbers on one line each: a matrix-free mapping a person can read.
    text = re.sub(r"\[\s+([^\[\]{}\"]*?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
    path.write_text(text + "\n")
    return path, spec, warnings
