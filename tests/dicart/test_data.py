from pathlib import Path

import numpy as np
import pytest

from dicart.data import DataError, GenConfig, generate, load_dataset


def test_generation_is_sharded_resumable_and_consistent(tmp_path: Path) -> None:
    config = GenConfig("laptop", "val", samples=3, shard_size=2, n_points=256)
    generate(config, tmp_path, workers=1)
    shards = sorted(tmp_path.glob("shard_*.npz"))
    assert [s.name for s in shards] == ["shard_00000.npz", "shard_00001.npz"]
    before = shards[0].stat().st_mtime_ns
    shards[1].unlink()  # as if killed before the last shard
    generate(config, tmp_path, workers=1)
    assert shards[0].stat().st_mtime_ns == before  # finished shards are not redone
    data = load_dataset(tmp_path)
    assert data["points"].shape == (3, 256, 3) and data["poses"].shape == (3, 2, 4, 4)
    assert set(np.unique(data["labels"])) <= {0, 1}
    # every labelled point lies in its part's ground-truth box (camera frame)
    for i in range(3):
        for k in range(2):
            pose, ext = data["poses"][i, k], data["extents"][i, k]
            local = (data["points"][i][data["labels"][i] == k] - pose[:3, 3]) @ pose[:3, :3]
            assert np.mean(np.all(np.abs(local) <= ext + 0.01, axis=1)) > 0.97
    with pytest.raises(DataError, match="another dataset"):
        generate(GenConfig("laptop", "val", samples=4, shard_size=2, n_points=256), tmp_path, workers=1)
    with pytest.raises(DataError, match="choose one of"):
        GenConfig("chair", "val", 3)
