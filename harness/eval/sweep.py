"""Tolerance curves (``apeloop sweep``): the noisy oracle over a grid of injected errors.

Each kind of error is swept on its own (``rot_deg``, ``trans_m``, ``axis_deg``) and all three
together, on the same seeds, each point an ordinary ``apeloop eval`` run in
``DIR/<task>/<kind>_<level>/``. ``DIR/sweep.json`` holds the curves: success rate with its
Wilson interval against injected error; :func:`harness.analysis.sweep.predict_success` reads
them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from harness.eval.config import EvalConfig
from harness.eval.jsonfiles import read_json
from harness.eval.rundir import write_json_atomic
from harness.eval.runner import run_eval

DEFAULT_LEVELS: dict[str, list[float]] = {
    "rot_deg": [0.0, 5.0, 10.0, 20.0, 30.0],
    "trans_m": [0.0, 0.01, 0.02, 0.03, 0.05],
    "axis_deg": [0.0, 5.0, 10.0, 20.0, 30.0],
}
COMBINED: list[tuple[float, float, float]] = [(0.0, 0.0, 0.0), (5.0, 0.01, 5.0), (10.0, 0.02, 10.0), (20.0, 0.04, 20.0)]


def _spec(kind: str, level: float) -> str:
    return f"noisy-oracle:{kind}={level:g}"


def run_sweep(
    task: str,
    out: Path,
    episodes: int = 20,
    seed: int = 0,
    levels: dict[str, list[float]] | None = None,
    workers: int = 0,
    on_point: Callable[[str, dict[str, Any]], None] | None = None,
    asset: str | None = None,
) -> dict[str, Any]:
    """Run (or resume) the sweep for ``task`` into ``out``; returns and writes its curves (on the
    procedural test split, or on the user objects of ``asset``)."""
    levels = levels or DEFAULT_LEVELS
    curves: dict[str, list[dict[str, Any]]] = {}

    def point(name: str, spec: str, level: Any) -> dict[str, Any]:
        summary = run_eval(EvalConfig(task, spec, episodes, seed, asset=asset), out / task / name, workers=workers)
        entry = {
            "level": level,
            "estimator": spec,
            "success_rate": summary.success_rate,
            "ci95": list(summary.success_ci95),
            "episodes": summary.episodes,
        }
        if on_point:
            on_point(name, entry)
        return entry

    for kind, values in levels.items():
        curves[kind] = [point(f"{kind}_{v:g}", _spec(kind, v), v) for v in values]
    curves["combined"] = [
        point(f"combined_{r:g}_{t:g}_{a:g}", f"noisy-oracle:rot_deg={r:g},trans_m={t:g},axis_deg={a:g}", [r, t, a])
        for r, t, a in COMBINED
    ]
    path = out / "sweep.json"
    data = read_json(path) if path.exists() else {}
    data[task] = {"episodes": episodes, "seed": seed, "curves": curves}
    if asset is not None:  # older sweep files have no key: the procedural test split
        data[task]["asset"] = EvalConfig(task, "oracle", asset=asset).asset
    write_json_atomic(path, data)
    return data[task]
