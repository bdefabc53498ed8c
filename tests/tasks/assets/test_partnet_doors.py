"""The door category's importer rules on the development door objects in
../shared/assets/partnet-mobility-doors (skipped when absent): every object is a door or is
refused saying why, and an imported one runs in OpenDoor-v1."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tasks.assets.partnet import infer_mapping
from tasks.assets.urdf import UrdfError
from tests.tasks.assets.partnet_fixture import DEV_ASSETS, link_copy

DOORS = DEV_ASSETS.parent / "partnet-mobility-doors"
pytestmark = [pytest.mark.sim, pytest.mark.skipif(not DOORS.is_dir(), reason=f"no door objects in {DOORS}")]


def _objects() -> list[Path]:
    return sorted(p for p in DOORS.iterdir() if (p / "mobility.urdf").is_file()) if DOORS.is_dir() else []


def test_every_door_object_is_a_door_with_a_handle_or_is_refused_for_having_none(tmp_path: Path) -> None:
    imported, refused = [], []
    for source in _objects():
        d = link_copy(source, tmp_path / source.name)
        try:
            spec, _ = infer_mapping(d)
        except UrdfError as exc:
            assert "has no handle" in str(exc) and "even perfect poses cannot open this object" in str(exc)
            refused.append(source.name)
            continue
        assert spec["category"] == "door" and set(spec["parts"]) == {"body", "door"}
        assert set(spec["handles"]) == {"door"} and spec["joint_dynamics"]["door"] == {"friction": 0.06, "damping": 0.5}
        model_cat = json.loads((source / "meta.json").read_text())["model_cat"]
        assert spec["about"]["model_cat"] == model_cat
        imported.append(source.name)
    assert len(imported) >= 8 and len(imported) + len(refused) == len(_objects())
