"""The geometry :mod:`tasks.assets.partnet` reads its rules from, for any object of the format.

- A **part's points** are those of its link and of every link fixed to it (PartNet-Mobility may
  split one rigid part into several links: a drawer and its handle, a screen and its bezel).
- A joint's **closed end** is the limit at which its part sticks out least from the root
  body's box (a closed drawer lies inside the carcass, a closed lid on the base, a closed door
  in its frame; open, each reaches out of it by about its travel or its size).
- A **hinge without limits** (``continuous``) closes where the lid lies flat on the base (its
  thinnest direction up, its centre over the base) and opens the way that lifts it.
- A drawer is **behind a door** when a kept-closed part stands in front of a quarter or more
  of its face, within its travel: the robot cannot reach its handle.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tasks.assets.spec import FloatArray
from tasks.assets.urdf import UrdfAsset
from tasks.assets.urdf_tree import Joint, UrdfError, UrdfTree, _geometry_points, _origin

UP = np.array([0.0, 0.0, 1.0])
Elements = list[tuple[Any, FloatArray]]
"""Geometry elements with each one's (4, 4) owner-link pose in the part link's frame."""


def mesh_name(elem: Any) -> str:
    """The mesh file an element names ('' for a primitive)."""
    mesh = elem.find("geometry/mesh")
    return str(mesh.get("filename", "")) if mesh is not None else ""


def elements(tree: UrdfTree, link: str, tag: str) -> Elements:
    """``link``'s ``tag`` (visual or collision) elements and those of the links fixed to it."""
    return [(e, t) for name, t in tree.fixed_group(link) for e in tree.links[name].findall(tag)]


def points(tree: UrdfTree, d: Path, items: Elements) -> FloatArray:
    """(N, 3) points of some geometry elements, in the part link's frame."""
    pts = [np.zeros((0, 3))]
    for elem, owner in items:
        if (geom := elem.find("geometry")) is not None:
            t = owner @ _origin(elem, f"{tree.path}: {elem.tag}")
            pts.append(_geometry_points(geom, d, f"{tree.path}: {elem.tag}") @ t[:3, :3].T + t[:3, 3])
    return np.concatenate(pts)


def part_points(tree: UrdfTree, d: Path, link: str, leave_out: frozenset[str] = frozenset()) -> FloatArray:
    """(N, 3) collision points of ``link``'s part (but meshes in ``leave_out``), in its frame."""
    return points(tree, d, [(e, t) for e, t in elements(tree, link, "collision") if mesh_name(e) not in leave_out])


def in_root(tree: UrdfTree, link: str, pts: FloatArray, q: dict[str, float] | None = None) -> FloatArray:
    """``pts`` of ``link``'s frame in the URDF root frame, at joint values ``q`` (else closed)."""
    t = tree.pose(link, q)
    return pts @ t[:3, :3].T + t[:3, 3]


def protrusion(pts: FloatArray, box: tuple[FloatArray, FloatArray]) -> float:
    """How far the farthest of ``pts`` lies outside the box (lo, hi)."""
    lo, hi = box
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - pts, pts - hi)), axis=1).max(initial=0.0))


def closed_at_upper(tree: UrdfTree, joint: Joint, pts: FloatArray, body: tuple[FloatArray, FloatArray]) -> bool:
    """Whether ``joint``'s part (``pts`` in its link frame) sticks out less from the body box at
    its upper limit than at its lower one."""
    out = [protrusion(in_root(tree, joint.child, pts, {joint.name: q}), body) for q in joint.limits]
    return out[1] < out[0] - 1e-6 * max(1.0, float(np.max(body[1] - body[0])))


def world_axis(tree: UrdfTree, joint: Joint) -> tuple[FloatArray, FloatArray]:
    """(pivot, unit axis) of ``joint`` in the URDF root frame, parent closed."""
    t = tree.pose(joint.parent) @ joint.origin
    return t[:3, 3], t[:3, :3] @ joint.axis


def hinge_range(tree: UrdfTree, joint: Joint, lid: FloatArray, base: FloatArray, opening: float) -> tuple[float, float]:
    """(lower, upper) of a lid's hinge that has none: ``opening`` rad from where the lid lies
    flat on the base, towards the side that lifts it (``lid``: points in its link frame;
    ``base``: the base's points in the root frame).

    Raises:
        UrdfError: the lid lies flat over the base at no angle.
    """
    centre = (lid.min(axis=0) + lid.max(axis=0)) / 2
    _, _, vt = np.linalg.svd(lid - lid.mean(axis=0), full_matrices=False)
    normal = vt[-1]  # the lid's thinnest direction, in its link frame
    lo, hi = base.min(axis=0), base.max(axis=0)
    slack = 0.05 * (hi - lo)

    def state(q: float) -> tuple[float, FloatArray]:
        t = tree.pose(joint.child, {joint.name: q})
        return abs(float(UP @ t[:3, :3] @ normal)), t[:3, :3] @ centre + t[:3, 3]

    def score(q: float) -> float:
        flat, c = state(q)
        over = bool(np.all(c[:2] >= lo[:2] - slack[:2]) and np.all(c[:2] <= hi[:2] + slack[:2]) and c[2] > lo[2])
        return flat if over else -1.0

    grid = np.linspace(-np.pi, np.pi, 721)
    q = float(grid[int(np.argmax([score(float(v)) for v in grid]))])
    if score(q) < 0.9:
        raise UrdfError(
            f"{tree.path}: joint {joint.name!r} has no limits and the lid lies flat on the base at no angle; "
            "give it <limit lower=... upper=...> in mobility.urdf"
        )
    fine = np.linspace(q - np.pi / 360, q + np.pi / 360, 201)
    q = float(fine[int(np.argmax([score(float(v)) for v in fine]))])
    step = np.deg2rad(10.0)
    up = state(q + step)[1][2] > state(q - step)[1][2]
    return (q, q + opening) if up else (q - opening, q)


def hinge_front(tree: UrdfTree, targets: list[Joint], reversed_: set[str], body: FloatArray) -> FloatArray:
    """Canonical x in the URDF root frame of a lid's object: from the hinge towards the base's
    centre, across the (horizontal) hinge axis."""
    pivot, axis = world_axis(tree, targets[0])
    if abs(axis @ UP) > 0.5:
        raise UrdfError(f"{tree.path}: the hinge {targets[0].name!r} is not horizontal (axis {axis.round(3)})")
    x = (body.min(axis=0) + body.max(axis=0)) / 2 - pivot
    x = x - UP * (x @ UP)
    return _unit_front(tree, x - axis * (x @ axis) / (axis @ axis))


def slide_front(tree: UrdfTree, targets: list[Joint], reversed_: set[str], body: FloatArray) -> FloatArray:
    """Canonical x in the URDF root frame of a cabinet: the direction its drawers open."""
    dirs = []
    for joint in targets:
        a = world_axis(tree, joint)[1] * (-1.0 if joint.name in reversed_ else 1.0)
        a = a - UP * (a @ UP)
        dirs.append(a / max(float(np.linalg.norm(a)), 1e-12))
    x = np.mean(dirs, axis=0)
    if any(float(a @ x) < np.cos(np.deg2rad(20)) * np.linalg.norm(x) for a in dirs):
        raise UrdfError(f"{tree.path}: the drawers slide in different directions; cannot tell the front")
    return _unit_front(tree, x)


def door_front(tree: UrdfTree, targets: list[Joint], reversed_: set[str], body: FloatArray) -> FloatArray:
    """Canonical x in the URDF root frame of an appliance: the door's outward normal, the
    horizontal axis along which the closed door is thinnest, pointing from the body's centre
    towards the door (the dataset's models are axis-aligned)."""
    door = in_root(tree, targets[0].child, part_points(tree, Path(tree.path).parent, targets[0].child))
    size = door.max(axis=0) - door.min(axis=0)
    horizontal = [i for i in range(3) if abs(UP[i]) < 0.5]
    k = min(horizontal, key=lambda i: size[i])
    x = np.zeros(3)
    centre = (body.min(axis=0) + body.max(axis=0)) / 2
    x[k] = 1.0 if door[:, k].mean() >= centre[k] else -1.0
    return _unit_front(tree, x)


def _unit_front(tree: UrdfTree, x: FloatArray) -> FloatArray:
    if np.linalg.norm(x) < 1e-6:
        raise UrdfError(f"{tree.path}: cannot tell the object's front from its geometry")
    x = x / np.linalg.norm(x)
    return np.where(np.abs(x) < 1e-9, 0.0, x)


def drawer_order(asset: UrdfAsset) -> list[str]:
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


def hidden_drawers(
    tree: UrdfTree, d: Path, drawers: list[Joint], kept: list[Joint], closed_q: dict[str, float], x: FloatArray
) -> dict[str, str]:
    """The drawers (child link -> the kept-closed link in front) that a closed door hides: a
    kept-closed part's collision element stands in front of a quarter or more of the drawer's
    face (its box across ``x``, the front, less a tenth each side), within its travel."""
    axes = np.stack([x, np.cross(UP, x), UP], axis=1)  # canonical x, y, z in the root frame
    boxes = []
    for joint in kept:
        for elem, t in elements(tree, joint.child, "collision"):
            p = in_root(tree, joint.child, points(tree, d, [(elem, t)]), closed_q) @ axes
            boxes.append((joint.child, p.min(axis=0), p.max(axis=0)))
    out: dict[str, str] = {}
    for joint in drawers:
        p = in_root(tree, joint.child, part_points(tree, d, joint.child), closed_q) @ axes
        lo, hi = p.min(axis=0), p.max(axis=0)
        margin = 0.1 * (hi - lo)
        face_lo, face_hi = lo[1:] + margin[1:], hi[1:] - margin[1:]
        area = float(np.prod(face_hi - face_lo))
        reach = hi[0] + (joint.limits[1] - joint.limits[0])
        covered: dict[str, float] = {}
        for link, b_lo, b_hi in boxes:
            if b_hi[0] <= hi[0] + 1e-3 or b_lo[0] >= reach:
                continue
            side = np.clip(np.minimum(b_hi[1:], face_hi) - np.maximum(b_lo[1:], face_lo), 0.0, None)
            covered[link] = covered.get(link, 0.0) + float(np.prod(side)) / max(area, 1e-12)
        if covered and max(covered.values()) >= 0.25:
            out[joint.child] = max(covered, key=lambda k: covered[k])
    return out
