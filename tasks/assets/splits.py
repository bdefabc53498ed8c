"""Disjoint train / validation / test instance splits.

An instance is named by its split and an index; its generator seed is the split's base plus
the index, and the bases are far enough apart that the splits never share a seed. Estimators
train on ``train``, select on ``val`` and the harness evaluates on ``test``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tasks.assets import drawer, laptop
from tasks.assets.spec import ArticulationSpec
from tasks.errors import TaskError

SPLIT_BASE: dict[str, int] = {"train": 0, "val": 10_000_000, "test": 20_000_000}
SPLIT_SIZE: dict[str, int] = {"train": 1_000_000, "val": 200, "test": 200}
GENERATORS: dict[str, Callable[[np.random.Generator, str], ArticulationSpec]] = {
    "drawer": drawer.generate,
    "laptop": laptop.generate,
}
CATEGORY_SALT: dict[str, int] = {"drawer": 1, "laptop": 2}


class SplitError(TaskError):
    """Unknown split or category, or an index outside the split."""


def instance_seed(category: str, split: str, index: int) -> int:
    """The generator seed of instance ``index`` of ``split``."""
    if split not in SPLIT_BASE:
        raise SplitError(f"unknown split {split!r}; choose one of {sorted(SPLIT_BASE)}")
    if category not in GENERATORS:
        raise SplitError(f"unknown category {category!r}; choose one of {sorted(GENERATORS)}")
    if not 0 <= index < SPLIT_SIZE[split]:
        raise SplitError(f"instance index {index} outside split {split!r} (0..{SPLIT_SIZE[split] - 1})")
    return SPLIT_BASE[split] + index


def make_instance(category: str, split: str, index: int) -> ArticulationSpec:
    """The procedural instance ``index`` of ``split`` for ``category``; a pure function."""
    seed = instance_seed(category, split, index)
    rng = np.random.default_rng([CATEGORY_SALT[category], seed])
    return GENERATORS[category](rng, f"{category}/{split}/{index}")
