"""What a run's user objects were: a fingerprint of the ``--asset`` directory (an object, or a
collection of them), kept beside the run as ``asset.json`` so that a resume on changed objects
is refused: an episode draws its object from the collection by its seed, so a collection with
an object added, removed or re-mapped would give the remaining seeds other episodes than the
recorded ones."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

from harness.eval.config import EvalConfig, RunError
from harness.eval.rundir import RunDir


def asset_fingerprint(asset: str | Path) -> dict[str, Any]:
    """``path`` (absolute), ``objects`` (the directories holding an ``apeloop.json``, relative,
    sorted; ``"."`` for a single object) and ``sha256`` over every mapping and URDF file's
    relative path and bytes (the meshes are left out: they are large, and a mapping or URDF
    names them)."""
    root = Path(asset).expanduser().absolute()
    files = sorted(p for p in root.rglob("*") if (p.name == "apeloop.json" or p.suffix == ".urdf") and p.is_file())
    digest = hashlib.sha256()
    for p in files:
        rel = p.relative_to(root).as_posix()
        digest.update(rel.encode() + b"\0" + p.read_bytes() + b"\0")
    objects = sorted(p.parent.relative_to(root).as_posix() for p in files if p.name == "apeloop.json")
    return {"path": str(root), "objects": objects, "sha256": digest.hexdigest()}


def check_asset_unchanged(out: Path, config: EvalConfig, has_records: bool) -> dict[str, Any] | None:
    """Refuse to add episodes to ``out`` when its objects changed since its episodes were
    recorded (moving the directory is fine); returns the fingerprint to keep as
    ``asset.json`` (None for a run without user objects)."""
    if config.asset is None:
        return None
    now = asset_fingerprint(config.asset)
    old = RunDir(out).fingerprint() if has_records else None
    if old is not None:
        if old.get("objects") != now["objects"]:
            added = sorted(set(now["objects"]) - set(old.get("objects") or []))
            gone = sorted(set(old.get("objects") or []) - set(now["objects"]))
            what = "; ".join(f"{k} {', '.join(v)}" for k, v in (("added", added), ("removed", gone)) if v)
            raise RunError(
                f"{out}: the objects of {config.asset} changed since its episodes were recorded "
                f"({what}); each episode draws its object by its seed, so the rest of the run would "
                "not be the same episodes; use a new --out"
            )
        if old.get("sha256") != now["sha256"]:
            raise RunError(
                f"{out}: an object's apeloop.json or URDF under {config.asset} changed since its episodes "
                "were recorded; use a new --out (or restore the files)"
            )
    return now
