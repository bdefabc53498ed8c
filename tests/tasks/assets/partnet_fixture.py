"""Small synthetic PartNet-Mobility objects for the tests, laid out as the dataset ships them:
y-up geometry with the front along +z, an empty root link ``base`` joined to the body by the
fixed joint whose rpy turns it upright, ``semantics.txt``, ``mobility_v2.json`` naming the
handle parts, ``meta.json`` with ``model_cat``, visuals named ``<part>-<id>``. Geometry is box
primitives (plus one mesh), in PartNet-Mobility's normalised units (about 1 m).

The dev objects of the dataset itself live in ``../shared/assets/partnet-mobility`` (never
copied into the repository); :func:`dev_objects` finds them and :func:`link_copy` makes a
writable directory of symbolic links to one of them, for its ``apeloop.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

from tests.tasks.user_asset import cube_obj

DEV_ASSETS = Path(__file__).resolve().parents[3] / ".." / "shared" / "assets" / "partnet-mobility"
UPRIGHT = '<joint name="joint_up" type="fixed"><origin rpy="1.570796326794897 0 -1.570796326794897" xyz="0 0 0"/><child link="{body}"/><parent link="base"/></joint>'


def _box(tag: str, centre: tuple[float, float, float], size: tuple[float, float, float], name: str = "") -> str:
    named = f' name="{name}"' if name else ""
    return (
        f'<{tag}{named}><origin xyz="{centre[0]} {centre[1]} {centre[2]}"/>'
        f'<geometry><box size="{size[0]} {size[1]} {size[2]}"/></geometry></{tag}>'
    )


def _link(name: str, boxes: list[tuple[str, tuple[float, float, float], tuple[float, float, float]]]) -> str:
    body = "".join(_box("visual", c, s, n) + _box("collision", c, s) for n, c, s in boxes)
    return f'<link name="{name}">{body}</link>'


def _write(d: Path, urdf: str, semantics: str, parts: list[dict[str, object]], model_cat: str) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "mobility.urdf").write_text(f'<?xml version="1.0"?>\n<robot name="synthetic">{urdf}</robot>\n')
    (d / "semantics.txt").write_text(semantics)
    (d / "mobility_v2.json").write_text(json.dumps(parts))
    (d / "meta.json").write_text(json.dumps({"model_cat": model_cat, "anno_id": d.name}))
    return d


def write_laptop(d: Path, lower: float = -1.5707963, upper: float = 0.6, axis: str = "-1 0 0") -> Path:
    """A laptop: base 1.2 wide (x), 0.8 deep (z), 0.05 thick (y); its lid stands open at q = 0
    on a hinge along the back edge (z = -0.4). With ``axis="-1 0 0"`` the lid is closed at the
    lower limit (-90 deg); with ``"1 0 0"`` and ``lower=-0.6, upper=1.5707963`` at the upper."""
    base = _link("link_0", [("keyboard-1", (0, 0, 0), (1.2, 0.05, 0.8))])
    # PartNet style: the lid's link frame sits on the hinge, its geometry offset by minus that.
    (d / "textured_objs").mkdir(parents=True, exist_ok=True)
    (d / "textured_objs" / "screen.obj").write_text(cube_obj((0.6, 0.375, 0.015)))
    (d / "textured_objs" / "screen.mtl").write_text("newmtl m\nKd 0.5 0.5 0.5\nmap_Kd ../images/texture_0.jpg\n")
    obj = (d / "textured_objs" / "screen.obj").read_text()
    (d / "textured_objs" / "screen.obj").write_text("mtllib screen.mtl\nusemtl m\n" + obj)
    mesh = '<geometry><mesh filename="textured_objs/screen.obj"/></geometry>'
    lid = (
        f'<link name="link_1"><visual name="screen-3"><origin xyz="0 0.375 -0.015"/>{mesh}</visual>'
        f'<collision><origin xyz="0 0.375 -0.015"/>{mesh}</collision></link>'
    )
    hinge = (
        f'<joint name="joint_1" type="revolute"><origin xyz="0 0.025 -0.4"/><axis xyz="{axis}"/>'
        f'<child link="link_1"/><parent link="link_0"/><limit lower="{lower}" upper="{upper}"/></joint>'
    )
    urdf = '<link name="base"/>' + base + UPRIGHT.format(body="link_0") + lid + hinge
    parts: list[dict[str, object]] = [
        {"id": 0, "parent": -1, "joint": "free", "name": "base_side", "parts": [{"id": 1, "name": "keyboard"}]},
        {"id": 1, "parent": 0, "joint": "hinge", "name": "shaft", "parts": [{"id": 3, "name": "screen"}]},
    ]
    return _write(d, urdf, "link_0 free laptop_base\nlink_1 hinge screen\n", parts, "Laptop")


# Drawers, front view (x to the viewer's right, y up): two side by side on top, one below, and
# a door under them. Links are numbered out of order so that sorting shows.
DRAWERS = {  # link -> (centre x, centre y, handle id)
    "link_1": (0.0, 0.2, 11),  # bottom
    "link_2": (0.25, 0.45, 12),  # top right
    "link_3": (-0.25, 0.45, 13),  # top left
}


def write_cabinet(
    d: Path,
    travel: float = 0.4,
    drawers: dict[str, tuple[float, float, int]] | None = None,
    bare: tuple[str, ...] = (),
    model_cat: str = "StorageFurniture",
) -> Path:
    """A cabinet 1.0 wide (x), 1.2 tall (y), 0.6 deep (z): a carcass, the :data:`DRAWERS` (each
    0.46 x 0.18 x 0.5 with a bar handle 0.3 long standing 0.03 proud of its front on 0.02 long
    posts; the drawer links in ``bare`` have a flush front, no handle) sliding along +z, and a
    door on a vertical hinge."""
    drawers = DRAWERS if drawers is None else drawers
    body = _link(
        "link_4",
        [
            ("shelf-20", (0, 0.59, 0), (1.0, 0.02, 0.6)),
            ("shelf-21", (0, -0.59, 0), (1.0, 0.02, 0.6)),
            ("side-22", (0.49, 0, 0), (0.02, 1.2, 0.6)),
            ("side-23", (-0.49, 0, 0), (0.02, 1.2, 0.6)),
            ("back-24", (0, 0, -0.29), (1.0, 1.2, 0.02)),
        ],
    )
    links, joints, semantics = [body], [], "link_0 hinge rotation_door\n"
    parts: list[dict[str, object]] = [
        {"id": 0, "parent": 4, "joint": "hinge", "name": "door", "parts": [{"id": 9, "name": "handle"}]}
    ]
    for link, (x, y, hid) in drawers.items():
        handle = [
            (f"handle-{hid}", (0, 0, 0.335), (0.3, 0.02, 0.01)),
            (f"handle-{hid}", (-0.14, 0, 0.315), (0.02, 0.02, 0.03)),
            (f"handle-{hid}", (0.14, 0, 0.315), (0.02, 0.02, 0.03)),
        ]
        box = [
            (f"drawer_front-{hid + 10}", (0, 0, 0.29), (0.46, 0.18, 0.02)),
            (f"drawer_bottom-{hid + 20}", (0, -0.08, 0.04), (0.46, 0.02, 0.5)),
        ]
        links.append(_link(link, box + ([] if link in bare else handle)))
        joints.append(
            f'<joint name="j_{link}" type="prismatic"><origin xyz="{x} {y} 0"/><axis xyz="0 0 1"/>'
            f'<child link="{link}"/><parent link="link_4"/><limit lower="0" upper="{travel}"/></joint>'
        )
        semantics += f"{link} slider drawer\n"
        parts.append(
            {
                "id": int(link[-1]),
                "parent": 4,
                "joint": "slider",
                "name": "drawer",
                "parts": [] if link in bare else [{"id": hid, "name": "handle"}],
            }
        )
    door = _link(
        "link_0",
        [("door-8", (0.48, -0.28, 0.01), (0.96, 0.56, 0.02)), ("handle-9", (0.85, -0.28, 0.04), (0.02, 0.2, 0.02))],
    )
    joints.append(
        '<joint name="j_door" type="revolute"><origin xyz="-0.48 0 0.3"/><axis xyz="0 -1 0"/>'
        '<child link="link_0"/><parent link="link_4"/><limit lower="0" upper="1.57"/></joint>'
    )
    semantics += "link_4 heavy furniture_body\n"
    parts.append({"id": 4, "parent": -1, "joint": "heavy", "name": "shelf", "parts": [{"id": 20, "name": "shelf"}]})
    urdf = '<link name="base"/>' + door + "".join(links) + UPRIGHT.format(body="link_4") + "".join(joints)
    return _write(d, urdf, semantics, parts, model_cat)


def dev_objects(category: str) -> list[Path]:
    """The dev objects of one PartNet-Mobility ``model_cat`` (empty when they are absent)."""
    if not DEV_ASSETS.is_dir():
        return []
    found = [p for p in sorted(DEV_ASSETS.iterdir()) if (p / "meta.json").is_file()]
    return [p for p in found if json.loads((p / "meta.json").read_text()).get("model_cat") == category]


def link_copy(source: Path, d: Path) -> Path:
    """A directory ``d`` of symbolic links to ``source``'s files: writable, for its mapping."""
    d.mkdir(parents=True)
    for f in source.iterdir():
        if f.name != "apeloop.json":
            (d / f.name).symlink_to(f.resolve())
    return d
