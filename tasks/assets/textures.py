"""Visual meshes whose textures are missing, made loadable.

PartNet-Mobility's ``.mtl`` files name textures under ``../images/``; copies of the dataset
that leave ``images/`` out (as several robotics repositories redistribute it) load into PhysX
but make SAPIEN's renderer fail at the first picture. :func:`strip_missing_textures` points each
such visual at a copy of its ``.obj`` in a cache directory, beside a copy of its materials
without the missing maps (colours and the textures that exist are kept), and leaves the
asset directory untouched.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

TEXTURE_KEYS = ("map_", "bump", "disp", "decal", "refl", "norm")


def _materials(obj: Path) -> list[Path]:
    try:
        lines = obj.read_text(errors="replace").splitlines()
    except OSError:
        return []
    return [obj.parent / line.split(maxsplit=1)[1].strip() for line in lines if line.startswith("mtllib ")]


def _fixed_material(mtl: Path) -> str | None:
    """The material file without its missing maps (existing ones made absolute); None when
    nothing is missing."""
    try:
        lines = mtl.read_text(errors="replace").splitlines()
    except OSError:
        return None
    out, missing = [], False
    for line in lines:
        words = line.split()
        if words and words[0].lower().startswith(TEXTURE_KEYS):
            texture = mtl.parent / words[-1]
            if not texture.is_file():
                missing = True
                continue
            line = " ".join([*words[:-1], str(texture.resolve())])
        out.append(line)
    return "\n".join(out) + "\n" if missing else None


def strip_missing_textures(robot: ET.Element, out_dir: Path, final_dir: Path | None = None) -> int:
    """Point every visual ``.obj`` of ``robot`` whose materials name a missing texture at a
    fixed copy; returns how many visuals were changed.

    Args:
        robot: A URDF ``<robot>`` element with absolute mesh paths (edited in place).
        out_dir: Where the copies are written (created when needed).
        final_dir: Where ``out_dir`` will be when the URDF is read (the visuals name that);
            default ``out_dir``.
    """
    fixed: dict[Path, Path] = {}
    changed = 0
    for visual in robot.iter("visual"):
        mesh = visual.find("geometry/mesh")
        name = mesh.get("filename", "") if mesh is not None else ""
        if mesh is None or not name.lower().endswith(".obj"):
            continue
        obj = Path(name)
        if obj not in fixed:
            fixed[obj] = obj
            materials = {m.resolve(): _fixed_material(m) for m in _materials(obj)}
            nested = all(m.is_relative_to(obj.parent) for m in materials)
            if not nested or all(text is None for text in materials.values()):
                continue
            folder = Path(f"mesh{len(fixed)}")  # one folder per copied mesh: names may repeat
            (out_dir / folder).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(obj, out_dir / folder / obj.name)
            for mtl, text in materials.items():
                target = out_dir / folder / mtl.relative_to(obj.parent)
                target.parent.mkdir(parents=True, exist_ok=True)
                if text is None:
                    shutil.copyfile(mtl, target)
                else:
                    target.write_text(text)
            fixed[obj] = (final_dir or out_dir) / folder / obj.name
        if fixed[obj] != obj:
            mesh.set("filename", str(fixed[obj]))
            changed += 1
    return changed
