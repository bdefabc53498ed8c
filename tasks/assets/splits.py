"""Disjoint train / validation / test instance splits.

An instance is named by its split and an index; its generator seed is the split's base plus
the index, and the bases are far enough apart that the splits never share a seed. Estimators
train on ``train``, select on ``val`` and the harness evaluates on ``test``.

A split may name a *family* of generators before a slash: ``varied/train``, ``varied/val`` and
``varied/test`` are drawer cabinets of varied layout (:mod:`tasks.assets.drawer_varied`),
seeded apart from the classic ones (a family salt in the generator's seed), so adding a family
changes no classic instance.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tasks.assets import drawer, drawer_varied, laptop
from tasks.assets.spec import ArticulationSpec
from tasks.errors import TaskError

SPLIT_BASE: dict[str, int] = {"train": 0, "val": 10_000_000, "test": 20_000_000}
SPLIT_SIZE: dict[str, int] = {"train": 1_000_000, "val": 200, "test": 200}
GENERATORS: dict[str, Callable[[np.random.Generator, str], ArticulationSpec]] = {
    "drawer": drawer.generate,
    "laptop": laptop.generate,
}
CATEGORY_SALT: dict[str, int] = {"drawer": 1, "laptop": 2}
FAMILIES: dict[str, dict[str, tuple[int, Callable[[np.random.Generator, str], ArticulationSpec]]]] = {
    "varied": {"drawer": (1, drawer_varied.generate_varied)},
}
"""Per family: the categories it has, each with its seed salt and generator."""


class SplitError(TaskError):
    """Unknown split or category, or an index outside the split."""


def _family(category: str, split: str) -> tuple[str | None, str]:
    """(family or None, base split) of a split name such as ``varied/test``."""
    if "/" not in split:
        return None, split
    family, base = split.split("/", 1)
    if family not in FAMILIES:
        raise SplitError(f"unknown split family {family!r} in {split!r}; choose one of {sorted(FAMILIES)}")
    if category not in FAMILIES[family]:
        raise SplitError(f"split family {family!r} has no {category!r}; it has {sorted(FAMILIES[family])}")
    return family, base


def split_size(category: str, split: str) -> int:
    """How many instances ``split`` holds for ``category``; :class:`SplitError` naming the
    valid splits otherwise."""
    _, base = _family(category, split)
    if base not in SPLIT_SIZE:
        families = [f"{f}/{b}" for f, cats in FAMILIES.items() if category in cats for b in sorted(SPLIT_SIZE)]
        raise SplitError(f"unknown split {split!r}; choose one of {sorted(SPLIT_SIZE) + families}")
    return SPLIT_SIZE[base]


def instance_seed(category: str, split: str, index: int) -> int:
    """The generator seed of instance ``index`` of ``split``."""
    if category not in GENERATORS:
        raise SplitError(f"unknown category {category!r}; choose one of {sorted(GENERATORS)}")
    size, (_, base) = split_size(category, split), _family(category, split)
    if not 0 <= index < size:
        raise SplitError(f"instance index {index} outside split {split!r} (0..{size - 1})")
    return SPLIT_BASE[base] + index


def make_instance(category: str, split: str, index: int) -> ArticulationSpec:
    """The procedural instance ``index`` of ``split`` for ``category``; a pure function."""
    seed = instance_seed(category, split, index)
    family, _ = _family(category, split)
    if family is None:  # the classic instances: seeded as they always were
        return GENERATORS[category](
            np.random.default_rng([CATEGORY_SALT[category], seed]), f"{category}/{split}/{index}"
        )
    salt, generate = FAMILIES[family][category]
    return generate(np.random.default_rng([CATEGORY_SALT[category], seed, salt]), f"{category}/{split}/{index}")
