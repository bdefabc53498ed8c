"""A fixed split of a collection of real objects into ``real-train`` and ``real-val``
(``apeloop asset split``).

The rule reads nothing but the objects' directory names and categories, so it splits any
collection the same way on any machine: within each category, the objects are ranked by the
SHA-256 of their name and the first ``round(val_share * n)`` (at least one of two or more) are
``real-val``. Adding objects to a collection moves none of the others between the halves' ranks,
only the count at the cut.

``split_collection`` writes ``OUT/real-train/<category>/<name>/`` and
``OUT/real-val/<category>/<name>/``: each a directory of symbolic links to the object's own files
(so ``apeloop asset import`` writes its ``apeloop.json`` there, never into the source), and
``OUT/split.json`` with the names of each half.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

from tasks.assets.partnet import read_category
from tasks.assets.urdf import MAPPING_FILE
from tasks.errors import TaskError

VAL_SHARE = 0.3
"""The share of each category's objects held out as ``real-val``."""
HALVES = ("real-train", "real-val")


def _rank(name: str) -> str:
    return hashlib.sha256(name.encode()).hexdigest()


def split_names(names: Iterable[str], val_share: float = VAL_SHARE) -> dict[str, list[str]]:
    """``{"real-train": [...], "real-val": [...]}`` of one category's object names (sorted)."""
    if not 0.0 < val_share < 1.0:
        raise TaskError(f"val_share must lie in (0, 1), got {val_share!r}")
    ranked = sorted(set(names), key=_rank)
    n_val = max(round(val_share * len(ranked)), 1) if len(ranked) >= 2 else 0
    train, val = HALVES
    return {train: sorted(ranked[n_val:]), val: sorted(ranked[:n_val])}


def _objects(src: Path) -> list[Path]:
    return sorted(d for d in src.iterdir() if d.is_dir() and (d / "mobility.urdf").is_file())


def split_collection(
    src: str | Path, out: str | Path, val_share: float = VAL_SHARE, category: str | None = None
) -> dict[str, dict[str, list[str]]]:
    """Split the objects of ``src`` (directories with a ``mobility.urdf``) into ``out`` (see the
    module doc); returns ``{category: {"real-train": names, "real-val": names}}``."""
    src, out = Path(src).resolve(), Path(out)
    objects = _objects(src) if src.is_dir() else []
    if not objects:
        raise TaskError(f"{src}: no object directories (with a mobility.urdf) to split")
    by_category: dict[str, list[Path]] = {}
    for d in objects:
        by_category.setdefault(read_category(d, category), []).append(d)
    result: dict[str, dict[str, list[str]]] = {}
    for cat, dirs in sorted(by_category.items()):
        halves = split_names([d.name for d in dirs], val_share)
        result[cat] = halves
        for half, names in halves.items():
            for name in names:
                _link_object(src / name, out / half / cat / name)
    (out / "split.json").write_text(
        json.dumps({"source": str(src), "val_share": val_share, "split": result}, indent=1) + "\n"
    )
    return result


def _link_object(src: Path, dst: Path) -> None:
    """``dst``: a directory of links to ``src``'s entries (its mapping left out: imported anew)."""
    dst.mkdir(parents=True, exist_ok=True)
    for entry in src.iterdir():
        link = dst / entry.name
        if entry.name == MAPPING_FILE or link.exists() or link.is_symlink():
            continue
        link.symlink_to(entry)
