"""Import a PartNet-Mobility object as the dataset ships it (``apeloop asset import DIR``).

:func:`infer_mapping` reads ``meta.json``, ``semantics.txt``, ``mobility_v2.json`` (or
``result.json``) and ``mobility.urdf`` and writes no matrix by hand: it infers the mapping that
:mod:`tasks.assets.urdf` loads. The rules, for any object of the format (the geometry they
rest on: :mod:`tasks.assets.partnet_geometry`):

- **Category**: ``meta.json``'s ``model_cat`` through the categories' importer rules
  (:func:`model_categories`: ``Laptop`` -> laptop, ``StorageFurniture`` and ``Table`` -> drawer),
  or the caller's override. Every rule below that is particular to a category is its kit's
  (:class:`tasks.assets.import_rules.ImportRules`); this module names no category.
- **Meshes**: a mesh file with no vertices is dropped with a warning (:mod:`tasks.assets.mesh_files`).
- **Parts** are rigid pieces: a link with every link fixed to it (a drawer whose handle is its
  own link is one part); a part's label is any of its links' ``semantics.txt`` labels.
- **Target parts**: laptop: the one revolute (or continuous) hinge whose part is labelled a
  screen; drawer: every prismatic part labelled ``drawer`` (the rules' ``target_labels``).
- **Root part**: the highest link with geometry in the rigid piece the targets hang from
  (``free laptop_base``, ``heavy furniture_body``; below PartNet-Mobility's empty ``base``).
- **Kept closed**: every other movable link (doors, sliding doors, a second screen...): welded
  to its parent at its closed state, so it counts as the part it hangs from; a continuous
  joint at 0, the pose the dataset models it in. A drawer behind a closed door (the robot cannot
  reach it) is kept closed too, and so is a drawer without a handle (the policy pulls handles); a
  cabinet whose every drawer is one of these, or that has none, is refused.
- **Closed state**: of each target and kept-closed joint, the limit at which its part sticks
  out least from the root body's box (a closed lid lies on the base, a closed drawer inside
  the carcass, an open one out of it); a joint closed at its upper limit is listed in
  ``reverse_joints``. A laptop hinge without limits gets ``joint_limits``: closed where the lid
  lies flat on the base, open :data:`~tasks.assets.sizing.FREE_HINGE_OPENING` from there.
- **Up**: the URDF root frame's z (PartNet-Mobility's meshes are y-up; the fixed joint under the
  empty ``base`` link turns them upright). **Front** (canonical x): drawer: the direction the
  drawers open; laptop: from the hinge towards the base's centre, across the hinge axis (the
  hinge then runs along the base's back edge, its axis canonical -y). Every part's axes are
  these at the closed state, as the procedural assets' are.
- **Drawer order**: top to bottom, then left to right as seen from the front (ascending
  canonical y); drawers whose centres lie within half a drawer's height form one row.
- **Scale**: a range that makes the object as large as real ones (:mod:`tasks.assets.sizing`).
- **Joint dynamics**: the rules' ``dynamics`` for every target (the dataset's joints have none).
- **Handles**: the meshes of a target's part that the dataset names ``handle``
  (:mod:`tasks.assets.partnet_handles`).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from harness.contract import CATEGORIES, ApeloopError, CategorySpec
from tasks.assets import partnet_geometry as g
from tasks.assets.import_rules import ImportRules
from tasks.assets.mesh_files import drop_empty_meshes
from tasks.assets.partnet_handles import handle_ids, handles
from tasks.assets.sizing import FREE_HINGE_OPENING, scale_range
from tasks.assets.urdf import MAPPING_FILE, UrdfError, asset_from_spec, missing_meshes
from tasks.assets.urdf_tree import MOVABLE, Joint, UrdfTree
from tasks.errors import TaskError


def importable() -> dict[str, tuple[CategorySpec, ImportRules]]:
    """The registered categories the importer takes (their kits name importer rules)."""
    out = {}
    for name in CATEGORIES.names():
        try:
            spec = CATEGORIES.get(name)
            if spec.importer:
                out[name] = (spec, spec.load("importer"))
        except ApeloopError:
            continue  # a broken plugin category: `apeloop list categories` says why
    return out


def model_categories() -> dict[str, str]:
    """``meta.json`` ``model_cat`` -> apeloop category, from the importer rules (a ``Table`` is a
    desk or table with a drawer: one without is refused for having no drawer)."""
    return {m: name for name, (_, rules) in importable().items() for m in rules.model_cats}


def _rules(category: str) -> tuple[CategorySpec, ImportRules]:
    known = importable()
    if category not in known:
        raise TaskError(f"unknown category {category!r}; accepted: {', '.join(sorted(known))}")
    return known[category]


def read_semantics(path: Path) -> dict[str, tuple[str, str]]:
    """``semantics.txt``: link -> (joint word, label), e.g. ``link_1 -> ('hinge', 'screen')``."""
    if not path.is_file():
        raise UrdfError(
            f"{path}: missing (PartNet-Mobility ships one with every object: a line 'link_name joint_type "
            "label' per link); copy it from the object's download"
        )
    out: dict[str, tuple[str, str]] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        words = line.split()
        if not words:
            continue
        if len(words) != 3:
            raise UrdfError(f"{path}: line {n} must be 'link joint_type label', got {line!r}")
        out[words[0]] = (words[1], words[2])
    return out


def _check_object_dir(d: Path) -> None:
    """Refuse, saying what it is, a directory that is no PartNet-Mobility object: none at all, a
    collection of objects (import each), or one without ``mobility.urdf``."""
    if not d.is_dir():
        raise UrdfError(f"{d}: no such directory")
    if (d / "mobility.urdf").is_file():
        return
    inner = sorted(p.parent.name for p in d.glob("*/mobility.urdf"))
    if inner:
        shown = ", ".join(inner[:4]) + (", ..." if len(inner) > 4 else "")
        raise UrdfError(
            f"{d}: a directory of {len(inner)} objects ({shown}), not one object; import each "
            f"(`apeloop asset import {d}` imports them all), then evaluate on the collection with --asset {d}"
        )
    raise UrdfError(
        f"{d}: no mobility.urdf here; a PartNet-Mobility object's directory holds mobility.urdf, "
        "semantics.txt, mobility_v2.json and meta.json"
    )


def read_category(d: Path, category: str | None) -> str:
    """The apeloop category: ``category`` if given, else from ``meta.json``'s ``model_cat``."""
    cats = model_categories()
    accepted = ", ".join(f"{k} ({v})" for k, v in sorted(cats.items()))
    if category is not None:
        _rules(category)
        return category
    meta = d / "meta.json"
    try:
        model_cat = json.loads(meta.read_text())["model_cat"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise UrdfError(f"{meta}: cannot read model_cat ({exc}); pass --category ({', '.join(importable())})") from exc
    if model_cat not in cats:
        raise UrdfError(
            f"{meta}: model_cat {model_cat!r} is not a category apeloop imports; accepted: {accepted} "
            "(or pass --category to treat it as one)"
        )
    return cats[model_cat]


def _labels(tree: UrdfTree, semantics: dict[str, tuple[str, str]], link: str) -> list[str]:
    """The ``semantics.txt`` labels of ``link``'s part (it and the links fixed to it)."""
    return [semantics[n][1] for n, _ in tree.fixed_group(link) if n in semantics]


def _targets(cat: str, tree: UrdfTree, semantics: dict[str, tuple[str, str]], where: Path) -> list[Joint]:
    """The joints of the target parts; refused, saying what the object has, when there are none
    (or several, for a category of one movable part)."""
    spec, rules = _rules(cat)
    movable = [j for j in tree.joints.values() if j.type in MOVABLE]
    labelled = [
        j for j in movable if any(w in lab for lab in _labels(tree, semantics, j.child) for w in rules.target_labels)
    ]
    targets = [j for j in labelled if j.type in rules.target_joints]
    single = len(spec.children) == 1
    if targets and single and len(targets) > 1 and rules.pick is not None:
        return [rules.pick(tree, where.parent, targets)]
    if targets and (not single or len(targets) == 1):
        return targets
    found = ", ".join(f"{j.child} ({' '.join(semantics.get(j.child, ('?', '?')))}, {j.type})" for j in movable)
    kind, label = " or ".join(rules.target_joints), " or ".join(rules.target_labels)
    word = "hinge" if spec.joint_type == "revolute" else "link"
    if single and targets:
        problem = f"a {cat} has one {kind} {word} labelled {label}, this object {len(targets)}"
    elif single:
        problem = f"a {cat} needs one {kind} {word} labelled {label}; this object has none"
    else:
        problem = f"a {cat} needs at least one {kind} {word} labelled {label}; this object has none{rules.no_target}"
    if labelled and not targets:
        problem += f" (links labelled {label} hang on other joint types)"
    raise UrdfError(f"{where}: {problem}; its movable links: {found or 'none'}")


def _root(tree: UrdfTree, d: Path, targets: list[Joint]) -> tuple[str, str]:
    """(root part's link, top of its rigid piece): the highest link with geometry in the piece
    the targets hang from (the biggest one where several are as high)."""
    tops = set()
    for joint in targets:
        link = joint.parent
        while link in tree.joints and tree.joints[link].type == "fixed":
            link = tree.joints[link].parent
        tops.add(link)
    if len(tops) != 1:
        raise UrdfError(f"{tree.path}: the target parts hang from different bodies {sorted(tops)}")
    top = tops.pop()
    solid = [n for n, _ in tree.fixed_group(top) if tree.links[n].find("collision") is not None]
    if not solid:
        raise UrdfError(f"{tree.path}: the body the target parts hang from ({top!r}) has no collision geometry")
    high = [n for n in solid if tree.depth(n) == min(tree.depth(m) for m in solid)]

    def size(link: str) -> float:
        p = g.part_points(tree, d, link)
        return float(np.prod(p.max(axis=0) - p.min(axis=0)))

    return (high[0] if len(high) == 1 else max(high, key=size)), top


def infer_mapping(directory: str | Path, category: str | None = None) -> tuple[dict[str, Any], list[str]]:
    """The mapping of a PartNet-Mobility object, by the rules of the module docstring.

    Args:
        directory: The object's directory, as the dataset ships it.
        category: ``laptop`` or ``drawer``; default: from ``meta.json``.

    Returns:
        The mapping (JSON-able, for ``apeloop.json``) and warnings (things that look wrong).

    Raises:
        UrdfError: a missing or malformed file, an unknown category, no target part.
        TaskError: an unknown ``category`` override.
    """
    d = Path(directory)
    _check_object_dir(d)
    cat = read_category(d, category)
    tree = UrdfTree(d / "mobility.urdf")
    semantics = read_semantics(d / "semantics.txt")
    missing_meshes(tree, d)
    warnings = drop_empty_meshes(tree, d)
    ids = handle_ids(d)  # the meshes the dataset names handles
    targets = _targets(cat, tree, semantics, d / "semantics.txt")
    root, top = _root(tree, d, targets)
    body = g.in_root(tree, top, g.part_points(tree, d, top))
    box = (body.min(axis=0), body.max(axis=0))
    limits = _free_hinge_limits(tree, d, targets, body, warnings)
    targets = [tree.joints[j.child] for j in targets]
    closed = [j for j in tree.joints.values() if j.type in MOVABLE and j not in targets]
    reversed_ = {
        j.name
        for j in (*targets, *closed)
        if j.type != "continuous" and g.closed_at_upper(tree, j, g.part_points(tree, d, j.child), box)
    }
    kit, rules = _rules(cat)
    front = rules.front(tree, targets, reversed_, body)
    if rules.select is not None:
        targets, closed = rules.select(tree, d, targets, closed, reversed_, front, ids, semantics, warnings)
    spec: dict[str, Any] = {
        "category": cat,
        "parts": {kit.root: root, **{f"part_{i}": j.child for i, j in enumerate(targets)}},
        "orientation": {"up": [0.0, 0.0, 1.0], "front": [round(float(v), 6) for v in front]},
        **({"joint_limits": limits} if limits else {}),
        "reverse_joints": sorted(reversed_),
        "keep_closed": [j.child for j in closed],
    }
    asset = _name_parts(d, spec, kit, rules)
    warnings += rules.checks(asset) if rules.checks else []
    _size_and_describe(spec, tree, d, asset, rules, ids, semantics)
    return spec, warnings


def _free_hinge_limits(
    tree: UrdfTree, d: Path, targets: list[Any], body: np.ndarray, warnings: list[str]
) -> dict[str, list[float]]:
    """Limits for the target hinges without any (``continuous``): closed where the lid lies flat,
    :data:`FREE_HINGE_OPENING` of opening; set on ``tree`` and returned for the mapping."""
    limits: dict[str, list[float]] = {}
    for joint in [j for j in targets if j.type == "continuous"]:
        lo, hi = g.hinge_range(tree, joint, g.part_points(tree, d, joint.child), body, FREE_HINGE_OPENING)
        limits[joint.name] = [round(lo, 6), round(hi, 6)]
        tree.set_limits(joint.name, *limits[joint.name])
        warnings.append(
            f"the hinge {joint.name!r} has no limits (continuous): closed where the lid lies flat, "
            f"{np.rad2deg(FREE_HINGE_OPENING):.0f} degrees of opening assumed ('joint_limits')"
        )
    return limits


def _name_parts(d: Path, spec: dict[str, Any], kit: CategorySpec, rules: ImportRules) -> Any:
    """Name the parts by the category's rule (drawers top to bottom, then left to right; the
    laptop's lid) in ``spec``; returns the asset the named mapping loads as."""
    asset = asset_from_spec(d, spec, d / MAPPING_FILE)
    order = [kit.root, *(rules.order(asset) if rules.order else asset.part_names[1:])]
    rename = dict(zip(order, [kit.root, *child_names(kit, len(order) - 1)], strict=True))
    spec["parts"] = {rename[p]: asset.part_links[p] for p in order}
    return asset_from_spec(d, spec, d / MAPPING_FILE)


def child_names(kit: CategorySpec, n: int) -> list[str]:
    """The names of ``n`` children: the category's, in order, then its last name's pattern
    continued (``drawer_4``: an object with more than the category allows is named in full, so
    the task's refusal can say which part to keep closed)."""
    last = kit.children[-1]
    stem = last.rstrip("0123456789")
    extra = [f"{stem}{i}" if stem != last else f"{last}_{i}" for i in range(len(kit.children), n)]
    return [*kit.children[:n], *extra]


def _size_and_describe(
    spec: dict[str, Any], tree: UrdfTree, d: Path, asset: Any, rules: ImportRules, ids: Any, semantics: dict[str, Any]
) -> None:
    """Add to ``spec`` the real-size scale range, the joints' dynamics, the measured handles and
    where the object came from."""
    half = asset.extents[asset.part_names[0]]
    measure, axis, (lo, hi) = rules.size
    raw = 2 * float(half[axis])
    tops = [float(half[2] + asset.closed_poses[p][2, 3]) for p in asset.part_names[1:]]
    (s_lo, s_hi), reach_note = scale_range((lo, hi), raw, max(tops), rules.reach)
    spec["scale"] = [float(f"{s_lo:.4g}"), float(f"{s_hi:.4g}")]
    spec["joint_dynamics"] = {p: dict(rules.dynamics) for p in asset.part_names[1:]}
    spec["handles"] = {
        p: {
            "center": h.center.round(5).tolist(),
            "axis": h.axis.tolist(),
            "normal": h.normal.tolist(),
            "length": round(h.length, 5),
            "thickness": round(h.thickness, 5),
            "clearance": round(h.clearance, 5),
        }
        for p, h in handles(tree, d, asset, ids, semantics).items()
    }
    try:
        model_cat = json.loads((d / "meta.json").read_text()).get("model_cat")
    except (OSError, ValueError, AttributeError):
        model_cat = None  # the category came from the caller
    spec["about"] = {
        "imported_by": "apeloop asset import",
        "source": "PartNet-Mobility",
        "id": d.name,
        "model_cat": model_cat,
        "labels": {link: " ".join(semantics.get(link, ("?", "?"))) for link in tree.links if link in semantics},
        "scale_from": f"{measure} {raw:.4g} in the URDF; real ones {lo:.2f}-{hi:.2f} m{reach_note}",
    }


def import_asset(
    directory: str | Path, category: str | None = None, out: str | Path | None = None, force: bool = False
) -> tuple[Path, dict[str, Any], list[str]]:
    """Infer the mapping (:func:`infer_mapping`) and write it.

    Args:
        directory: The object's directory.
        category: Category override.
        out: Where to write the mapping; default ``directory/apeloop.json``.
        force: Overwrite an existing mapping.

    Returns:
        The mapping's path, the mapping and the warnings.

    Raises:
        TaskError: the mapping exists and ``force`` is not set, or inference failed.
    """
    path = Path(out) if out is not None else Path(directory) / MAPPING_FILE
    if path.exists() and not force:
        raise TaskError(f"{path}: a mapping is already there; pass --force to overwrite it")
    spec, warnings = infer_mapping(directory, category)
    text = json.dumps(spec, indent=2)
    # Lists of numbers on one line each: a matrix-free mapping a person can read.
    text = re.sub(r"\[\s+([^\[\]{}\"]*?)\s+\]", lambda m: "[" + " ".join(m.group(1).split()) + "]", text)
    path.write_text(text + "\n")
    return path, spec, warnings
