"""Paired comparison of runs on the same seeds (``apeloop compare``)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from harness.eval.config import EvalConfig, HarnessError
from harness.eval.records import Run
from harness.eval.rundir import RunDir
from harness.metrics.stats import mcnemar_exact, spearman

ERROR_KEYS = ("rotation_error_deg", "translation_error_m", "axis_angle_error_deg")


class CompareError(HarnessError, ValueError):
    """Two runs cannot be paired (other tasks, no shared seeds)."""


SCENE_KEYS = ("split", "asset")
"""Configuration that decides which objects a run's episodes show: runs pair only where it agrees."""
SENSING_KEYS = ("depth_noise", "viewpoint", "n_points", "policy")
"""Configuration that changes what the estimator sees or the robot does on the same objects: runs
that differ in it still pair (sensing against sensing), and the comparison says so."""


def config_of(run: Run) -> dict[str, Any]:
    """The run's configuration as its summary recorded it (empty for a summary without one)."""
    return dict(run.summary.provenance.get("config") or {})


def scene_of(run: Run) -> str:
    """The objects a run's episodes show, in words: the split, or the ``--asset`` directory."""
    c = config_of(run)
    return f"asset {c['asset']}" if c.get("asset") else f"split {c.get('split', 'test')}"


def scene_id(run: Run) -> str:
    """What :func:`scene_of` names, independent of where the objects lie: the split, or the
    fingerprint of the run's objects (``asset.json``; the path for a run written before it)."""
    c = config_of(run)
    if not c.get("asset"):
        return f"split {c.get('split', 'test')}"
    try:
        fingerprint = RunDir(run.path).fingerprint()
    except ValueError:  # a malformed one: the path, as for a run written before it
        fingerprint = None
    return f"objects {fingerprint['sha256']}" if fingerprint and "sha256" in fingerprint else f"asset {c['asset']}"


DEFAULTS = {k: {f.name: f.default for f in dataclasses.fields(EvalConfig)}[k] for k in ("split", *SENSING_KEYS)}
"""The configuration a run label leaves unsaid: :class:`~harness.eval.config.EvalConfig`'s defaults."""


def run_label(run: Run) -> str:
    """The estimator, with what sets its run apart from a default one: ``dicart (asset cabinets,
    depth_noise realistic)``; the bare estimator for a run on the test split with defaults."""
    c = config_of(run)
    said = [f"asset {Path(str(c['asset'])).name}"] if c.get("asset") else []
    said += [
        f"{k} {c[k]}" for k, v in DEFAULTS.items() if k in c and c[k] != v and not (k == "split" and c.get("asset"))
    ]
    return run.summary.estimator + (f" ({', '.join(said)})" if said else "")


def _shown(value: Any) -> str:
    """A configuration value in a message: ``none`` for an unset one."""
    return "none" if value is None else repr(value)


def _differences(a: Run, b: Run, keys: tuple[str, ...]) -> dict[str, list[Any]]:
    ca, cb = config_of(a), config_of(b)
    return {k: [ca.get(k), cb.get(k)] for k in keys if ca.get(k) != cb.get(k)}


def compare_pair(a: Run, b: Run) -> dict[str, Any]:
    """Success difference with an exact McNemar test, and paired error differences (b - a).

    Raises:
        CompareError: other tasks, no shared seeds, or episodes of other objects (another split
            or ``--asset``: the same seed shows another instance).
    """
    if a.summary.task != b.summary.task:
        raise CompareError(f"cannot pair runs of different tasks: {a.summary.task} vs {b.summary.task}")
    sa, sb = a.by_seed(), b.by_seed()
    seeds = sorted(set(sa) & set(sb))
    if not seeds:
        raise CompareError(f"{a.path} and {b.path} share no seeds")
    other = [x for x in seeds if sa[x].instance != sb[x].instance]
    if other:
        diff = "; ".join(f"{k} {_shown(u)} against {_shown(v)}" for k, (u, v) in _differences(a, b, SCENE_KEYS).items())
        raise CompareError(
            f"{a.path} and {b.path} are not the same episodes: seed {other[0]} shows {sa[other[0]].instance!r} "
            f"in one and {sb[other[0]].instance!r} in the other ({len(other)} of {len(seeds)} shared seeds differ"
            + (f"; {diff}" if diff else "")
            + "); runs pair only on the same objects"
        )
    succ_a = [sa[s].success for s in seeds]
    succ_b = [sb[s].success for s in seeds]
    diffs: dict[str, Any] = {}
    for key in ERROR_KEYS:
        d = [sb[s].target_error(key) - sa[s].target_error(key) for s in seeds]
        finite = [x for x in d if math.isfinite(x)]
        diffs[key] = {"median_difference": float(np.median(finite)) if finite else None, "paired": len(finite)}
    return {
        "a": {"path": str(a.path), "estimator": a.summary.estimator, "success_rate": float(np.mean(succ_a))},
        "b": {"path": str(b.path), "estimator": b.summary.estimator, "success_rate": float(np.mean(succ_b))},
        "task": a.summary.task,
        "scene": scene_of(a),
        "differs": _differences(a, b, SENSING_KEYS),
        "paired_episodes": len(seeds),
        "success_difference": float(np.mean(succ_b) - np.mean(succ_a)),
        "mcnemar": mcnemar_exact(succ_a, succ_b),
        "error_differences": diffs,
    }


def error_success_correlation(runs: list[Run]) -> dict[str, float | None]:
    """Spearman correlation across runs between each median target error and success rate."""
    out: dict[str, float | None] = {}
    rates = [r.summary.success_rate for r in runs]
    for key in ERROR_KEYS:
        med = [r.median_target_error(key) for r in runs]
        med = [m if math.isfinite(m) else 1e9 for m in med]
        out[key] = spearman(med, rates)
    return out


def compare_runs(runs: list[Run]) -> dict[str, Any]:
    """The first run against every other, plus the rank correlation across all of them."""
    return {
        "pairs": [compare_pair(runs[0], other) for other in runs[1:]],
        "rank_correlation_error_vs_success": error_success_correlation(runs) if len(runs) >= 3 else None,
    }


def to_markdown(result: dict[str, Any]) -> str:
    """A markdown rendering of :func:`compare_runs`."""
    lines = [
        "# apeloop comparison",
        "",
        "| task | A | B | paired | success A | success B | B - A | A only | B only | McNemar p | Δ trans (m) | Δ rot (deg) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in result["pairs"]:
        m, d = p["mcnemar"], p["error_differences"]

        def f(x: float | None, fmt: str) -> str:
            return "n/a" if x is None else format(x, fmt)

        lines.append(
            f"| {p['task']} | {p['a']['estimator']} | {p['b']['estimator']} | {p['paired_episodes']} | {p['a']['success_rate']:.3f} | {p['b']['success_rate']:.3f} | "
            f"{p['success_difference']:+.3f} | {m['a_only']} | {m['b_only']} | {m['p_value']:.4g} | "
            f"{f(d['translation_error_m']['median_difference'], '+.4f')} | {f(d['rotation_error_deg']['median_difference'], '+.2f')} |"
        )
    scenes = sorted({p["scene"] for p in result["pairs"] if p.get("scene")})
    lines += ["", f"Objects: {', '.join(scenes)}."] if scenes else []
    for p in result["pairs"]:
        for k, (u, v) in p.get("differs", {}).items():
            lines.append(
                f"- {p['a']['estimator']} and {p['b']['estimator']} differ in {k}: {_shown(u)} against {_shown(v)}"
            )
    rc = result.get("rank_correlation_error_vs_success")
    if rc:
        lines += ["", "Rank correlation (Spearman) across runs between median target-part error and success rate:", ""]
        lines += [f"- {k}: {'n/a' if v is None else f'{v:+.3f}'}" for k, v in rc.items()]
    return "\n".join(lines) + "\n"
