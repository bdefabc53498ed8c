"""Collections of user objects (tasks.assets.collection): which directories are objects, how a
broken or unmapped one is refused before any episode, and the seeded choice of an episode's
object (tasks.placement.episode_object). No simulator: the task classes only check."""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from tasks import cli
from tasks.assets.collection import collection_members, is_collection, load_user_assets
from tasks.assets.splits import SPLIT_SIZE
from tasks.assets.urdf import UrdfError
from tasks.errors import TaskError
from tasks.kits import LAPTOP
from tasks.open_laptop import OpenLaptopEnv
from tasks.placement import OBJECT_STREAM, episode_instance, episode_object, seeded_rng
from tests.tasks.assets.partnet_fixture import write_cabinet, write_laptop
from tests.tasks.user_asset import write_asset

pytestmark = pytest.mark.unit


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APELOOP_CACHE", str(tmp_path / "cache"))


def _collection(root: Path, names: tuple[str, ...] = ("b_notebook", "a_notebook", "c_notebook")) -> Path:
    for name in names:
        write_asset(root / name)
    return root


def _run(argv: list[str]) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="apeloop")
    cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return int(args.func(args))


# --- the seeded choice ------------------------------------------------------------------------


def test_an_episode_s_object_depends_on_its_seed_alone_and_every_object_is_drawn() -> None:
    seeds = list(range(3000))
    draws = [episode_object(s, 3) for s in seeds]
    assert draws == [episode_object(s, 3) for s in seeds]  # reproducible
    assert draws[:100] == [episode_object(s, 3) for s in reversed(seeds[:100])][::-1]  # order-free
    assert set(draws[:20]) == {0, 1, 2}  # a short run already meets every object
    counts = Counter(draws)
    assert all(abs(counts[i] / len(seeds) - 1 / 3) < 0.03 for i in range(3)), counts
    assert {episode_object(s, 1) for s in range(50)} == {0}


def test_the_object_stream_is_new_so_older_episodes_reproduce() -> None:
    assert OBJECT_STREAM not in (0, 1, 2, 3, 17)  # the streams single objects and procedural ones use
    for seed in (0, 7, 123456):
        assert episode_object(seed, 5) == int(np.random.default_rng([seed, OBJECT_STREAM]).integers(5))
        # the procedural instance and a user asset's scale still come from streams 0 and 3
        assert episode_instance(seed, "test") == int(np.random.default_rng([seed, 0]).integers(SPLIT_SIZE["test"]))
        assert seeded_rng(seed, 3).uniform() == np.random.default_rng([seed, 3]).uniform()


# --- what a collection is ---------------------------------------------------------------------


def test_a_collection_loads_every_object_in_name_order(tmp_path: Path) -> None:
    root = _collection(tmp_path / "set")
    (root / "textures").mkdir()  # neither urdf nor mapping: not an object
    (root / ".hidden").mkdir()
    write_asset(root / ".hidden" / "x")
    (root / "notes.txt").write_text("not an object")
    assert is_collection(root) and not is_collection(root / "a_notebook") and not is_collection(tmp_path / "nowhere")
    assert [p.name for p in collection_members(root)] == ["a_notebook", "b_notebook", "c_notebook"]
    assets = load_user_assets(root, LAPTOP)
    assert [a.instance_id for a in assets] == ["urdf/a_notebook", "urdf/b_notebook", "urdf/c_notebook"]
    assert [a.instance_id for a in load_user_assets(root / "b_notebook", LAPTOP)] == ["urdf/b_notebook"]
    OpenLaptopEnv.check_asset(root)  # accepted
    OpenLaptopEnv.check_asset(str(root / "a_notebook"))  # one object, as before


def test_a_collection_of_linked_objects_keeps_the_link_names(tmp_path: Path) -> None:
    source = write_laptop(tmp_path / "store" / "10040")
    from tasks.assets.partnet import import_asset

    import_asset(source)
    root = tmp_path / "laptops"
    root.mkdir()
    (root / "first").symlink_to(source)
    write_asset(root / "second")
    assets = load_user_assets(root, LAPTOP)
    assert [a.instance_id for a in assets] == ["urdf/first", "urdf/second"]
    assert assets[0].scale_range is not None and assets[1].scale_range is None


def test_a_broken_object_is_refused_naming_it_and_every_other_broken_one(tmp_path: Path) -> None:
    root = _collection(tmp_path / "set")
    write_asset(root / "d_meshless", mesh=False)
    write_asset(root / "e_cabinet", category="drawer")
    with pytest.raises(UrdfError) as info:
        OpenLaptopEnv.check_asset(root)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{root}: 2 of its 5 objects cannot run: ")
    assert str(root / "d_meshless") in message and "lid.obj does not exist" in message
    assert f"{root / 'e_cabinet'}: the asset is a 'drawer'" in message
    assert "a_notebook" not in message  # the good ones are not named
    with pytest.raises(UrdfError, match=re.escape(str(root / "d_meshless"))):
        OpenLaptopEnv(asset=root)  # the task refuses it before building anything


def test_an_object_that_the_task_refuses_is_named_with_the_fix(tmp_path: Path) -> None:
    root = _collection(tmp_path / "set", ("a",))
    d = write_asset(root / "short_hinge")
    urdf = (d / "mobility.urdf").read_text().replace('upper="2.4"', 'upper="1.0"')
    (d / "mobility.urdf").write_text(urdf)
    with pytest.raises(UrdfError, match=r"short_hinge/mobility.urdf: part 'lid' .* turns only 57.3 degrees"):
        OpenLaptopEnv.check_asset(root)


def test_an_object_without_a_mapping_is_reported_with_the_import_command(tmp_path: Path) -> None:
    root = _collection(tmp_path / "set", ("a",))
    for name in ("raw_1", "raw_2"):
        (write_asset(root / name) / "apeloop.json").unlink()
    with pytest.raises(UrdfError) as info:
        OpenLaptopEnv.check_asset(root)
    message = str(info.value)
    assert message.startswith(f"{root}: 2 of its 3 objects have no apeloop.json (raw_1, raw_2)")
    assert f"apeloop asset import {root / 'raw_1'}" in message


@pytest.mark.parametrize("layout", ["empty", "junk"])
def test_a_directory_that_is_neither_an_object_nor_a_collection_is_refused(tmp_path: Path, layout: str) -> None:
    d = tmp_path / "nothing"
    d.mkdir()
    if layout == "junk":
        (d / "meshes").mkdir()
        (d / "semantics.txt").write_text("link_0 free base\n")
    with pytest.raises(UrdfError, match=rf"^{re.escape(str(d))}: neither a user asset .* nor a collection"):
        OpenLaptopEnv.check_asset(d)
    with pytest.raises(UrdfError, match=r"nowhere: no such directory \(--asset takes"):  # no directory at all
        OpenLaptopEnv.check_asset(tmp_path / "nowhere")


def test_asset_check_describes_every_object_of_a_collection(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _collection(tmp_path / "set", ("a", "b"))
    assert _run(["asset", "check", str(root)]) == 0
    out = capsys.readouterr().out
    assert "urdf/a: a laptop" in out and "urdf/b: a laptop" in out and "OpenLaptop-v2 accepts it" in out
    assert "warning" not in out  # the notebooks are laptop-sized
    mapping = json.loads((root / "a" / "apeloop.json").read_text())
    (root / "a" / "apeloop.json").write_text(json.dumps({**mapping, "scale": 0.2}))  # a 5 cm laptop
    assert _run(["asset", "check", str(root)]) == 0  # it runs...
    assert re.search(
        r"warning: the base's width is 0\.064-0\.064 m; real ones are 0\.30-0\.40 m", capsys.readouterr().out
    )
    (root / "a" / "apeloop.json").write_text(json.dumps(mapping))
    write_asset(root / "c", mesh=False)
    assert _run(["asset", "check", str(root)]) == 1
    out = capsys.readouterr().out
    assert "OpenLaptop-v2 refuses it" in out and str(root / "c") in out


def test_a_collection_is_refused_by_eval_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from harness.cli import main

    root = _collection(tmp_path / "set", ("a",))
    write_asset(root / "b_broken", mesh=False)
    out = tmp_path / "run"
    argv = ["eval", "--task", "OpenLaptop-v2", "--estimator", "oracle", "--asset", str(root), "--out", str(out)]
    assert main([*argv, "--episodes", "2", "--quiet", "--workers", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(root / "b_broken") in err[0] and "lid.obj does not exist" in err[0]
    assert not out.exists()


def test_asset_import_of_a_collection_imports_each_object_without_a_mapping(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "raw"
    write_laptop(root / "l1")
    write_laptop(root / "l2")
    assert _run(["asset", "import", str(root)]) == 0
    out = capsys.readouterr().out
    assert "2 objects, 0 already mapped" in out and "OpenLaptop-v2 accepts it" in out
    assert (root / "l1" / "apeloop.json").exists() and (root / "l2" / "apeloop.json").exists()
    assert _run(["asset", "import", str(root)]) == 0  # again: nothing to do, the same check
    assert "2 objects, 2 already mapped" in capsys.readouterr().out
    with pytest.raises(TaskError, match=r"a collection.s objects each keep theirs"):
        _run(["asset", "import", str(root), "--out", str(tmp_path / "m.json")])


def test_asset_import_of_a_collection_names_every_object_it_refuses_and_maps_the_others(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = tmp_path / "raw"
    write_laptop(root / "a_laptop")
    write_cabinet(root / "b_flush", drawers={"link_1": (0.0, 0.2, 11)}, bare=("link_1",))
    write_cabinet(root / "c_flush", drawers={"link_1": (0.0, 0.2, 11)}, bare=("link_1",))
    assert _run(["asset", "import", str(root)]) == 2
    out = capsys.readouterr().out
    assert (
        "refused 2 of 3 objects" in out
        and "b_flush: " in out
        and "c_flush: " in out
        and "no drawer has a handle" in out
    )
    assert (root / "a_laptop" / "apeloop.json").exists()
    assert not (root / "b_flush" / "apeloop.json").exists() and not (root / "c_flush" / "apeloop.json").exists()
