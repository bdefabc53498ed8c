from pathlib import Path

import pytest

from dicart.data import GenConfig, generate
from dicart.train import TrainConfig, train


@pytest.fixture(scope="session")
def tiny_laptop_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four rendered laptop samples of 128 points."""
    data = tmp_path_factory.mktemp("tiny-laptop-data")
    generate(GenConfig("laptop", "val", samples=4, shard_size=4, n_points=128), data, workers=1)
    return data


@pytest.fixture(scope="session")
def tiny_laptop_model(tiny_laptop_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A laptop checkpoint trained for one epoch on the four samples (quality irrelevant)."""
    config = TrainConfig("laptop", epochs=1, batch=4, val_samples=2, val_reverse_steps=2)
    return train(config, tiny_laptop_data, tiny_laptop_data, tmp_path_factory.mktemp("tiny-run"), log=lambda _: None)
