"""User objects for a task: one object's directory (:mod:`tasks.assets.urdf`), or a collection.

A collection is a directory of object directories, for a benchmark over several real objects::

    laptops/
      10040/   mobility.urdf  semantics.txt  apeloop.json  textured_objs/ ...
      10211/   ...
      9960/    ...

``DIR`` names one object when ``DIR/mobility.urdf`` exists, else a collection: every
subdirectory holding a ``mobility.urdf`` (or an ``apeloop.json``) is one of its objects, in the
order of their names (so that a seed draws the same object on every file system); other and
hidden subdirectories are not. Every object is loaded and checked against the task up front,
exactly as a single one is, so that a broken object fails before any episode, named. An
episode then draws its object from its seed (:func:`tasks.placement.episode_object`) and its
scale as a single object's; each keeps its own instance id (``urdf/<directory name>``).
"""

from __future__ import annotations

import os
from pathlib import Path

from harness.contract.categories import CategorySpec
from tasks.assets.fit import check_fit
from tasks.assets.urdf import MAPPING_FILE, UrdfAsset, UrdfError, load_urdf_asset
from tasks.errors import TaskError

URDF_FILE = "mobility.urdf"


def is_collection(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a directory of objects rather than one object (or nothing at all)."""
    d = Path(path)
    return d.is_dir() and not (d / URDF_FILE).exists()


def collection_members(path: str | os.PathLike[str]) -> list[Path]:
    """The object directories of a collection, sorted by name.

    Raises:
        UrdfError: ``path`` cannot be listed, holds no object (it is then neither an object nor
            a collection), or holds objects without a mapping (the message names them and the
            command that writes their mappings).
    """
    d = Path(path)
    try:
        subdirs = sorted((p for p in d.iterdir() if p.is_dir() and not p.name.startswith(".")), key=lambda p: p.name)
    except OSError as exc:
        raise UrdfError(f"{d}: cannot list the collection: {exc}") from exc
    members = [p for p in subdirs if (p / URDF_FILE).is_file() or (p / MAPPING_FILE).is_file()]
    if not members:
        raise UrdfError(
            f"{d}: neither a user asset (no {URDF_FILE}) nor a collection of them (no subdirectory holds one)"
        )
    unmapped = [p for p in members if not (p / MAPPING_FILE).exists()]
    if unmapped:
        # Not skipped: a benchmark that silently left objects out would report on another set.
        names = ", ".join(p.name for p in unmapped[:10]) + (
            f" and {len(unmapped) - 10} more" if len(unmapped) > 10 else ""
        )
        raise UrdfError(
            f"{d}: {len(unmapped)} of its {len(members)} objects {'has' if len(unmapped) == 1 else 'have'} "
            f"no {MAPPING_FILE} ({names}); "
            f"write each one's with `apeloop asset import {unmapped[0]}`"
        )
    return members


def load_checked(path: str | os.PathLike[str], category: CategorySpec, success_amount: float | None) -> UrdfAsset:
    """One object, loaded and checked against ``category``'s task (:func:`~tasks.assets.fit.check_fit`).

    Raises:
        UrdfError: it cannot be loaded or does not fit; one line, naming the file.
    """
    try:
        asset = load_urdf_asset(path)
    except UrdfError as exc:
        if "\n" not in str(exc):
            raise
        raise UrdfError(" ".join(str(exc).split())) from exc  # one line, for the command line
    return check_fit(asset, category, success_amount, path)


def load_user_assets(
    path: str | os.PathLike[str], category: CategorySpec, success_amount: float | None = None
) -> tuple[UrdfAsset, ...]:
    """The object at ``path``, or every object of the collection there, each loaded and checked.

    Args:
        path: An object's directory or a collection's (see the module docstring).
        category: The task's category.
        success_amount: The task's success amount (m or rad); default the category's.

    Returns:
        The objects, in the collection's order (one for an object's directory).

    Raises:
        UrdfError: one line naming every object that cannot run (its file and the reason), or
            what is wrong with the collection itself (:func:`collection_members`).
    """
    if not is_collection(path):
        return (load_checked(path, category, success_amount),)
    members = collection_members(path)
    assets, problems = [], []
    for member in members:  # every object, so that one run of the check names all broken ones
        try:
            assets.append(load_checked(member, category, success_amount))
        except TaskError as exc:
            message = " ".join(str(exc).split())
            problems.append(message if str(member) in message else f"{member}: {message}")
    if problems:
        raise UrdfError(f"{path}: {len(problems)} of its {len(members)} objects cannot run: " + "; ".join(problems))
    return tuple(assets)
