"""``apeloop gen-data``: the rendered samples (simulator)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dicart.data import GenConfig, generate, load_dataset, pad_parts
from dicart.errors import DataError
from harness.contract import CATEGORIES
from tests.dicart.conftest import FIXTURES
from tests.reproducibility import require_locked_numbers

pytestmark = pytest.mark.sim


def test_generation_is_sharded_resumable_and_consistent(tmp_path: Path) -> None:
    config = GenConfig("laptop", "val", samples=3, shard_size=2, n_points=256)
    generate(config, tmp_path, workers=1)
    shards = sorted(tmp_path.glob("shard_*.npz"))
    assert [s.name for s in shards] == ["shard_00000.npz", "shard_00001.npz"]
    before = shards[0].stat().st_mtime_ns
    shards[1].unlink()  # as if killed before the last shard
    done: list[tuple[int, int]] = []
    generate(config, tmp_path, workers=1, on_shard=lambda d, n: done.append((d, n)))
    assert shards[0].stat().st_mtime_ns == before  # finished shards are not redone
    assert done == [(2, 2)]
    data = load_dataset(tmp_path)
    assert data["points"].shape == (3, 256, 3) and data["poses"].shape == (3, 2, 4, 4)
    assert data["points"].dtype == np.float32 and data["labels"].dtype == np.int16
    assert set(np.unique(data["labels"])) <= {0, 1}
    # every labelled point lies in its part's ground-truth box (camera frame)
    for i in range(3):
        for k in range(2):
            pose, ext = data["poses"][i, k], data["extents"][i, k]
            local = (data["points"][i][data["labels"][i] == k] - pose[:3, 3]) @ pose[:3, :3]
            assert np.mean(np.all(np.abs(local) <= ext + 0.01, axis=1)) > 0.97
    with pytest.raises(DataError, match="another dataset"):
        generate(GenConfig("laptop", "val", samples=4, shard_size=2, n_points=256), tmp_path, workers=1)


@pytest.mark.parametrize("category", ["laptop", "drawer"])
def test_generation_writes_the_reference_samples(category: str, tmp_path: Path) -> None:
    """The first two val samples (with and without depth noise), array for array, bit for bit,
    as the reference holds them (see ``fixtures/README.md``; written before samples carried the
    category's largest layout, so the reference is padded here: a classic drawer's fifth slot is
    absent)."""
    require_locked_numbers()
    generate(GenConfig(category, "val", samples=2, shard_size=2, n_points=128), tmp_path, workers=1)
    got = load_dataset(tmp_path)
    with np.load(FIXTURES / "gen_data_reference.npz") as ref:
        want = {k.split("/")[1]: ref[k] for k in ref.files if k.startswith(f"{category}/")}
    want = pad_parts(want, len(CATEGORIES.get(category).parts))
    assert want["present"].sum(axis=1).tolist() == ([2, 2] if category == "laptop" else [4, 4])
    assert set(got) == set(want) | {"instances"}  # the reference predates the instances
    assert all(i.startswith(f"{category}/val/") for i in got.pop("instances"))
    assert want["noisy"].tolist() == [True, False]
    for key, value in want.items():
        assert got[key].dtype == value.dtype and np.array_equal(got[key], value), key


def test_bad_arguments_and_empty_datasets_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="unknown category 'chair'; choose one of \\['door', 'drawer', 'laptop'"):
        GenConfig("chair", "val", 3)
    with pytest.raises(DataError, match="unknown split 'dev'; choose one of"):
        GenConfig("drawer", "dev", 3)
    with pytest.raises(DataError, match=">= 1"):
        GenConfig("drawer", "val", 0)
    with pytest.raises(DataError, match="noise_fraction"):
        GenConfig("drawer", "val", 3, noise_fraction=1.5)
    assert GenConfig("drawer", "val", 1001, shard_size=500).n_shards == 3
    with pytest.raises(DataError, match="no shards; run apeloop gen-data first"):
        load_dataset(tmp_path)


@pytest.mark.sim
def test_imported_objects_render_through_the_observation_path(tmp_path: Path) -> None:
    """gen-data --asset: each sample draws one of the collection's objects from its seed, as an
    episode does, with the same labels and ground truth as the procedural samples; an old
    dataset.json without the field still resumes."""
    import json

    from tasks.assets.partnet import import_asset
    from tests.tasks.assets.partnet_fixture import write_laptop

    collection = tmp_path / "objects"
    for name in ("a", "b"):
        import_asset(write_laptop(collection / name))
    out = tmp_path / "real"
    config = GenConfig("laptop", "train", samples=6, shard_size=3, n_points=128, asset=str(collection))
    generate(config, out, workers=1)
    got = load_dataset(out)
    assert got["points"].shape == (6, 128, 3) and set(np.unique(got["labels"])) <= {0, 1}
    assert set(got["instances"]) <= {"urdf/a", "urdf/b"} and len(set(got["instances"])) == 2
    assert got["seeds"].tolist() == [config.sample_seed(k) for k in range(6)]
    assert got["present"].all() and np.isfinite(got["poses"]).all()
    # the points lie on the object: within its ground-truth boxes' reach
    centres = got["poses"][:, :, :3, 3]
    assert np.linalg.norm(got["points"].mean(axis=1) - centres.mean(axis=1), axis=1).max() < 0.3
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["asset"] == str(collection.resolve())
    with pytest.raises(DataError, match="family split"):
        GenConfig("laptop", "varied/train", samples=1, asset=str(collection))
