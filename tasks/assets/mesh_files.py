"""The mesh files a URDF names, checked before the object is built: a mesh file that holds no
vertex (an empty file, or a Wavefront OBJ without a single ``v`` line, as some PartNet-Mobility
collision meshes are) is dropped from the tree with a note naming it, instead of refusing the
whole object; the rest of the part's geometry stands for it."""

from __future__ import annotations

from pathlib import Path

from tasks.assets.urdf_tree import GEOMETRY, UrdfTree


def has_no_vertices(path: Path) -> bool:
    """Whether the mesh file ``path`` holds no vertex: empty, or an OBJ without a ``v`` line
    (other formats are judged by their size only; an unreadable one fails where it is read)."""
    if path.stat().st_size == 0:
        return True
    if path.suffix.lower() != ".obj":
        return False
    data = path.read_bytes()
    return not any(data.startswith(v) or b"\n" + v in data for v in (b"v ", b"v\t"))


def drop_empty_meshes(tree: UrdfTree, d: Path) -> list[str]:
    """Remove from ``tree`` every visual and collision element whose mesh file (relative to
    ``d``) has no vertices; one note per element removed (``mesh ... (link_2 collision) has no
    vertices: dropped``). Missing files are :func:`tasks.assets.urdf.missing_meshes`' to refuse."""
    notes = []
    for link, elem in tree.links.items():
        for tag in GEOMETRY:
            for item in list(elem.findall(tag)):
                mesh = item.find("geometry/mesh")
                name = "" if mesh is None else str(mesh.get("filename", "")).removeprefix("package://")
                if name and (d / name).is_file() and has_no_vertices(d / name):
                    elem.remove(item)
                    notes.append(f"mesh {name} ({link} {tag}) has no vertices: dropped")
    return notes
