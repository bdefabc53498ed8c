"""A run's objects are fingerprinted (``asset.json``): a resume on a collection with an object
added, removed or re-mapped is refused; moving or retyping the directory is not a change."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from harness.eval.assets import asset_fingerprint, check_asset_unchanged
from harness.eval.config import EvalConfig, RunError
from tests.tasks.user_asset import write_asset

pytestmark = pytest.mark.unit


def _run(out: Path, asset: Path, has_records: bool = True) -> dict | None:
    found = check_asset_unchanged(out, EvalConfig("OpenLaptop-v2", "oracle", asset=str(asset)), has_records)
    if found is not None:
        (out / "asset.json").write_text(json.dumps(found))
    return found


def test_a_changed_collection_is_refused_and_a_moved_one_is_not(tmp_path: Path) -> None:
    root = tmp_path / "laptops"
    write_asset(root / "a")
    out = tmp_path / "run"
    out.mkdir()
    first = _run(out, root)
    assert first is not None and first["objects"] == ["a"] and first["path"] == str(root)
    assert _run(out, root) == first  # the same objects: resumes
    write_asset(root / "b")  # one object more: the seeds would draw other objects
    with pytest.raises(RunError, match=r"objects of .* changed .*\(added b\)"):
        _run(out, root)
    shutil.rmtree(root / "b")
    mapping = json.loads((root / "a" / "apeloop.json").read_text())
    mapping["scale"] = 0.5  # the same object, re-mapped
    (root / "a" / "apeloop.json").write_text(json.dumps(mapping))
    with pytest.raises(RunError, match=r"apeloop\.json or URDF .* changed"):
        _run(out, root)
    # a run that has recorded nothing yet takes the objects as they are now
    assert _run(out, root, has_records=False)["sha256"] != first["sha256"]
    moved = tmp_path / "elsewhere"
    root.rename(moved)
    assert _run(out, moved)["objects"] == ["a"]  # moved, not changed
    assert check_asset_unchanged(out, EvalConfig("OpenLaptop-v2", "oracle"), True) is None


def test_the_fingerprint_reads_mappings_and_urdfs_not_meshes(tmp_path: Path) -> None:
    one = write_asset(tmp_path / "one")
    fp = asset_fingerprint(one)
    assert fp["objects"] == ["."]
    (one / "lid.obj").write_text("v 0 0 0\n")  # a mesh edit is not seen (the URDF names the mesh)
    assert asset_fingerprint(one)["sha256"] == fp["sha256"]
    (one / "mobility.urdf").write_text((one / "mobility.urdf").read_text() + "\n")
    assert asset_fingerprint(one)["sha256"] != fp["sha256"]


def test_an_asset_path_is_one_run_however_it_is_typed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    rel = EvalConfig("OpenLaptop-v2", "oracle", asset="objects/../objects")
    assert rel.asset == os.path.join(str(tmp_path), "objects")
    assert rel == EvalConfig("OpenLaptop-v2", "oracle", asset=str(tmp_path / "objects"))
    assert EvalConfig.from_dict(rel.to_dict()) == rel
