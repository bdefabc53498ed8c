"""A part's canonical box from its link's collision geometry: the points of every collision
element in the link's frame, turned into the part's canonical axes, and the box that holds them
(its centre as an offset from the link's frame, its half extents)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from harness.contract.geometry import make_pose
from tasks.assets.spec import FloatArray
from tasks.assets.urdf_tree import UrdfError, UrdfTree, _geometry_points, _origin


def collision_points(link_elem: Any, d: Path, urdf: Path, link: str, part: str) -> FloatArray:
    """The points of a link's collision geometry in the link's frame, (N, 3)."""
    pts = []
    for col in link_elem.findall("collision"):
        where = f"{urdf}: link {link!r} collision"
        geom = col.find("geometry")
        if geom is None:
            raise UrdfError(f"{where}: no <geometry>")
        local = _geometry_points(geom, d, where)
        t = _origin(col, where)
        pts.append(local @ t[:3, :3].T + t[:3, 3])
    if not pts:
        raise UrdfError(f"{urdf}: link {link!r} of part {part!r} has no collision geometry")
    return np.concatenate(pts)


def part_boxes(
    tree: UrdfTree,
    d: Path,
    part_links: dict[str, str],
    rotations: dict[str, Any],
    axes: FloatArray | None,
    t_root: FloatArray,
    map_path: Path,
) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
    """Each part's canonical box: the offset (link frame to box centre, canonical axes) and the
    half extents of its collision geometry. The axes are the mapping's ``canonical_rotation`` of
    the link, else the object's ``orientation`` carried into the link's frame, else the link's."""
    offsets: dict[str, FloatArray] = {}
    extents: dict[str, FloatArray] = {}
    for part, link in part_links.items():
        pts = collision_points(tree.links[link], d, tree.path, link, part)
        if link in rotations:
            try:
                rot = np.asarray(rotations[link], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise UrdfError(f"{map_path}: canonical_rotation of {link!r} is not a matrix: {exc}") from exc
        elif axes is not None:
            # The object's axes, from the URDF root frame into this link's frame at closed.
            rot = tree.pose(link)[:3, :3].T @ t_root[:3, :3].T @ axes
        else:
            rot = np.eye(3)
        if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
            raise UrdfError(f"{map_path}: canonical_rotation of {link!r} is not a rotation matrix")
        canon = pts @ rot  # (N, 3) in canonical axes
        lo, hi = canon.min(axis=0), canon.max(axis=0)
        offsets[part] = make_pose(rot, rot @ ((lo + hi) / 2))
        extents[part] = np.maximum((hi - lo) / 2, 1e-4)
    return offsets, extents
