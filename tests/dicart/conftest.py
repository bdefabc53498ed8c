"""Fixtures of the DICArt tests: a synthetic dataset and a model trained on it (no simulator),
and a few rendered samples (simulator)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import torch

from dicart.checkpoint import TrainConfig
from dicart.trainer import train
from tests.dicart.synthetic import write_dataset

FIXTURES = Path(__file__).parent / "fixtures"


@pytest.fixture
def one_thread() -> Iterator[None]:
    """One torch thread for the test (the reference outputs were written with one)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def synthetic_laptop(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight synthetic laptop samples of 64 points."""
    return write_dataset(tmp_path_factory.mktemp("synthetic-laptop"), "laptop", 8)


@pytest.fixture(scope="session")
def synthetic_drawer(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight synthetic drawer samples of 64 points."""
    return write_dataset(tmp_path_factory.mktemp("synthetic-drawer"), "drawer", 8)


@pytest.fixture(scope="session")
def tiny_laptop_model(synthetic_laptop: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A laptop checkpoint trained for one epoch on the synthetic samples (quality irrelevant)."""
    config = TrainConfig("laptop", epochs=1, batch=4, val_samples=2, val_reverse_steps=2)
    return train(config, synthetic_laptop, synthetic_laptop, tmp_path_factory.mktemp("tiny-run"), log=lambda _: None)
