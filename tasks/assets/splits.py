"""Disjoint train / validation / test instance splits.

An instance is named by its split and an index; its generator seed is the split's base plus
the index, and the bases are far enough apart that the splits never share a seed. Estimators
train on ``train``, select on ``val`` and the harness evaluates on ``test``.

A split may name a *family* of generators before a slash: ``varied/train``, ``varied/val`` and
``varied/test`` are drawer cabinets of varied layout (:mod:`tasks.assets.drawer_varied`),
seeded apart from the classic ones (a family salt in the generator's seed), so adding a family
changes no classic instance. A category's kit names its generators and families
(:attr:`harness.contract.CategorySpec.generators`).
"""

from __future__ import annotations

import numpy as np

from harness.contract import CATEGORIES, ApeloopError, CategorySpec
from tasks.assets.spec import ArticulationSpec
from tasks.errors import TaskError

SPLIT_BASE: dict[str, int] = {"train": 0, "val": 10_000_000, "test": 20_000_000}
SPLIT_SIZE: dict[str, int] = {"train": 1_000_000, "val": 200, "test": 200}


class SplitError(TaskError):
    """Unknown split or category, or an index outside the split."""


def _kit(category: str) -> CategorySpec:
    """The category's kit, which names its generators; :class:`SplitError` for an unknown one."""
    if category not in CATEGORIES:
        raise SplitError(f"unknown category {category!r}; choose one of {CATEGORIES.names()}")
    try:
        spec: CategorySpec = CATEGORIES.get(category)
    except ApeloopError as exc:
        raise SplitError(str(exc)) from exc
    if "" not in spec.generators:
        raise SplitError(f"category {category!r} has no procedural instances (its kit names no generator)")
    return spec


def _family(category: str, split: str) -> tuple[str | None, str]:
    """(family or None, base split) of a split name such as ``varied/test``."""
    if "/" not in split:
        return None, split
    family, base = split.split("/", 1)
    families = {f: name for name in CATEGORIES.names() for f in _kit_families(name)}
    if family not in families:
        raise SplitError(f"unknown split family {family!r} in {split!r}; choose one of {sorted(families)}")
    if family not in _kit(category).generators:
        have = sorted(name for name in CATEGORIES.names() if family in _kit_families(name))
        raise SplitError(f"split family {family!r} has no {category!r}; it has {have}")
    return family, base


def _kit_families(category: str) -> list[str]:
    """The split families (not the classic one) a registered category's kit names."""
    try:
        return [f for f in CATEGORIES.get(category).generators if f]
    except ApeloopError:
        return []


def split_size(category: str, split: str) -> int:
    """How many instances ``split`` holds for ``category``; :class:`SplitError` naming the
    valid splits otherwise."""
    _, base = _family(category, split)
    if base not in SPLIT_SIZE:
        families = [f"{f}/{b}" for f in _kit_families(category) for b in sorted(SPLIT_SIZE)]
        raise SplitError(f"unknown split {split!r}; choose one of {sorted(SPLIT_SIZE) + families}")
    return SPLIT_SIZE[base]


def instance_seed(category: str, split: str, index: int) -> int:
    """The generator seed of instance ``index`` of ``split``."""
    _kit(category)
    size, (_, base) = split_size(category, split), _family(category, split)
    if not 0 <= index < size:
        raise SplitError(f"instance index {index} outside split {split!r} (0..{size - 1})")
    return SPLIT_BASE[base] + index


def make_instance(category: str, split: str, index: int) -> ArticulationSpec:
    """The procedural instance ``index`` of ``split`` for ``category``; a pure function. Seeded
    by the category's salt (its kit's classic generator's), the instance seed and, for a family,
    the family's salt."""
    seed = instance_seed(category, split, index)
    family, _ = _family(category, split)
    spec = _kit(category)
    salt, generate = spec.generator("")
    if family is None:  # the classic instances: seeded as they always were
        return generate(np.random.default_rng([salt, seed]), f"{category}/{split}/{index}")  # type: ignore[no-any-return]
    family_salt, generate = spec.generator(family)
    return generate(np.random.default_rng([salt, seed, family_salt]), f"{category}/{split}/{index}")  # type: ignore[no-any-return]
