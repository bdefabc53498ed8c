"""``apeloop asset split``: a fixed rule by name within each category, halves as collections of
links that import without touching the source."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from tasks.assets.real_split import split_collection, split_names
from tasks.errors import TaskError
from tests.tasks.assets.partnet_fixture import write_cabinet, write_laptop

pytestmark = pytest.mark.unit


def test_the_rule_ranks_by_the_names_hash_within_a_category() -> None:
    names = [str(i) for i in range(10)]
    halves = split_names(names, 0.3)
    expected_val = sorted(sorted(names, key=lambda n: hashlib.sha256(n.encode()).hexdigest())[:3])
    assert halves["real-val"] == expected_val
    assert sorted(halves["real-train"] + halves["real-val"]) == sorted(names)
    # adding objects never moves an old one from val to train unless the cut moves past it
    more = split_names([*names, "a", "b", "c"], 0.3)
    ranked = sorted([*names, "a", "b", "c"], key=lambda n: hashlib.sha256(n.encode()).hexdigest())
    assert more["real-val"] == sorted(ranked[:4])
    assert split_names(["only"], 0.3) == {"real-train": ["only"], "real-val": []}  # one object trains
    assert split_names(["x", "y"], 0.1)["real-val"] != []  # at least one of two or more is held out
    with pytest.raises(TaskError, match="val_share"):
        split_names(names, 1.0)


def test_a_collection_splits_by_category_into_links(tmp_path: Path) -> None:
    src = tmp_path / "collection"
    for i in range(4):
        write_laptop(src / f"lap{i}")
    for i in range(3):
        write_cabinet(src / f"cab{i}")
    (src / "notes").mkdir()  # not an object: ignored
    out = tmp_path / "split"
    result = split_collection(src, out, 0.3)
    assert set(result) == {"laptop", "drawer"}
    assert len(result["laptop"]["real-val"]) == 1 and len(result["drawer"]["real-val"]) == 1
    for cat, halves in result.items():
        for half, names in halves.items():
            for name in names:
                d = out / half / cat / name
                assert (d / "mobility.urdf").is_symlink()
                assert (d / "mobility.urdf").resolve() == (src / name / "mobility.urdf").resolve()
    assert json.loads((out / "split.json").read_text())["split"] == result
    assert split_collection(src, out, 0.3) == result  # safe to run again


def test_the_halves_import_without_writing_into_the_source(tmp_path: Path) -> None:
    from tasks.assets.partnet import import_asset

    src = tmp_path / "collection"
    for i in range(2):
        write_laptop(src / f"lap{i}")
    result = split_collection(src, tmp_path / "split")
    (name,) = result["laptop"]["real-val"]
    import_asset(tmp_path / "split" / "real-val" / "laptop" / name)
    assert (tmp_path / "split" / "real-val" / "laptop" / name / "apeloop.json").is_file()
    assert not (src / name / "apeloop.json").exists()


def test_an_empty_collection_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match="no object directories"):
        split_collection(tmp_path, tmp_path / "out")


def test_the_command_prints_each_half(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from harness.cli import main

    src = tmp_path / "collection"
    for i in range(3):
        write_laptop(src / f"lap{i}")
    assert main(["asset", "split", str(src), "--out", str(tmp_path / "s"), "--val-share", "0.34"]) == 0
    out = capsys.readouterr().out
    assert (
        f"{tmp_path / 's'}/real-val/laptop: 1 objects" in out
        and f"{tmp_path / 's'}/real-train/laptop: 2 objects" in out
    )
