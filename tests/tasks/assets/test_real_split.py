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


def test_the_split_records_its_rule_and_takes_the_share_and_category_given(tmp_path: Path) -> None:
    """``split.json`` names the source, the share and the halves; a share of 0.5 holds out half of
    four objects where 0.3 holds out one; ``category`` overrides what meta.json says (a collection
    without meta.json still splits); a share of 0 or 1 is refused."""
    src = tmp_path / "collection"
    for i in range(4):
        write_laptop(src / f"lap{i}")
    out = tmp_path / "split"
    result = split_collection(src, out, 0.5)
    assert len(result["laptop"]["real-val"]) == 2
    written = json.loads((out / "split.json").read_text())
    assert written == {"source": str(src.resolve()), "val_share": 0.5, "split": result}
    for d in src.iterdir():
        (d / "meta.json").unlink()
    assert set(split_collection(src, tmp_path / "as-drawers", 0.3, category="drawer")) == {"drawer"}
    for share in (0.0, 1.0, -0.1):
        with pytest.raises(TaskError, match=r"val_share must lie in \(0, 1\)"):
            split_names(["a", "b"], share)
    with pytest.raises(TaskError, match="no object directories"):
        split_collection(src / "lap0" / "mobility.urdf", tmp_path / "from-a-file")


def test_an_objects_links_leave_out_its_mapping_and_a_rerun_adds_what_is_new(tmp_path: Path) -> None:
    """Each object's directory links every file of the source object but its ``apeloop.json``
    (imported anew in the split), a rerun keeps existing links (a dangling one included) and
    links files added to the source since."""
    src = tmp_path / "collection"
    for i in range(2):
        write_laptop(src / f"lap{i}")
    for d in src.iterdir():
        (d / "apeloop.json").write_text("{}")
        for k in range(8):
            (d / f"extra{k}.txt").write_text(str(k))
    out = tmp_path / "split"
    result = split_collection(src, out)
    (name,) = result["laptop"]["real-val"]
    linked = out / "real-val" / "laptop" / name
    assert not (linked / "apeloop.json").exists()
    assert sorted(p.name for p in linked.iterdir()) == sorted(
        p.name for p in (src / name).iterdir() if p.name != "apeloop.json"
    )
    (linked / "extra0.txt").unlink()
    (linked / "extra0.txt").symlink_to(tmp_path / "nowhere")  # a dangling link where one was: kept
    (src / name / "added.txt").write_text("new")
    split_collection(src, out)
    assert (linked / "added.txt").is_symlink()
    assert (linked / "extra0.txt").is_symlink() and not (linked / "extra0.txt").exists()
