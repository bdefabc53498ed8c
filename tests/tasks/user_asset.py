"""A small user URDF asset (a notebook: a base box and a mesh lid on a hinge) for the tests."""

from __future__ import annotations

import json
from pathlib import Path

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


def cube_obj(half: tuple[float, float, float]) -> str:
    """A Wavefront OBJ box with the given half-sizes (m), centred on the origin."""
    v = [(sx * half[0], sy * half[1], sz * half[2]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    faces = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {a} {b} {c}\nf {a} {c} {d}" for a, b, c, d in faces]
    return "\n".join(lines) + "\n"


def write_asset(
    d: Path, urdf: str = URDF, mesh: bool = True, parts: dict[str, str] | None = None, category: str = "laptop"
) -> Path:
    """Write the notebook asset (or a broken variant of it) into directory ``d``; returns ``d``."""
    d.mkdir(parents=True, exist_ok=True)
    (d / "mobility.urdf").write_text(urdf)
    (d / "semantics.txt").write_text("link_0 free base\nlink_1 hinge lid\n")
    if mesh:
        (d / "lid.obj").write_text(cube_obj((0.115, 0.16, 0.004)))
    mapping = {
        "category": category,
        "parts": parts or {"base": "link_0", "lid": "link_1"},
        "handles": {
            "lid": {"center": [0.115, 0, 0], "axis": [0, 1, 0], "normal": [1, 0, 0], "length": 0.15, "thickness": 0.008}
        },
    }
    (d / "apeloop.json").write_text(json.dumps(mapping))
    return d
