"""Speed/accuracy curves (``apeloop curve``): one estimator over a grid of its own options.

Every point of the grid (``--vary steps=5,10,20 --vary hypotheses=1,4``: their product) is an
ordinary ``apeloop eval`` run, on the same seeds, in ``DIR/<task>/<point>/`` (``steps-10``,
``steps-10_hypotheses-4``), so a curve resumes as a run does and each point can be reported or
compared on its own. ``DIR/curve.json`` holds per task and point: success with its Wilson
interval; the target part's rotation and translation errors, mean and median, each with a 95 %
bootstrap interval over episodes (estimates that failed are counted, not averaged); the
estimate's median time and its median share of an episode. With a reference point
(``--reference steps=100``), each point also says whether its success and mean target errors lie
inside the reference's intervals.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from harness.contract.registry import RegistryError, parse_spec, parse_value
from harness.eval.config import EvalConfig
from harness.eval.jsonfiles import read_json
from harness.eval.records import Run
from harness.eval.rundir import load_run, write_json_atomic
from harness.eval.runner import run_eval
from harness.metrics.stats import bootstrap_ci

ERRORS = {"rot_deg": "rotation_error_deg", "trans_m": "translation_error_m", "front_m": "front_error_m"}
"""The target errors of a point: its name in ``curve.json`` and the record's error key."""


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``["steps=5,10", "hypotheses=1,4"]`` -> ``[("steps", [5, 10]), ("hypotheses", [1, 4])]``."""
    axes: list[tuple[str, list[Any]]] = []
    for item in items:
        key, eq, values = item.partition("=")
        key = key.strip()
        if not eq or not key or not values.strip():
            raise RegistryError(f"--vary {item!r}: expected OPTION=V1,V2,...")
        if key in (k for k, _ in axes):
            raise RegistryError(f"--vary {key}: given twice")
        axes.append((key, [parse_value(v.strip()) for v in values.split(",")]))
    return axes


def grid(axes: Sequence[tuple[str, Sequence[Any]]]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, the first axis slowest."""
    keys = [k for k, _ in axes]
    return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in axes))]


def point_name(options: Mapping[str, Any]) -> str:
    return "_".join(f"{k}-{v}" for k, v in options.items())


def point_spec(estimator: str, options: Mapping[str, Any]) -> str:
    """The estimator spec with ``options`` set (over the spec's own values of the same keys)."""
    name, base = parse_spec(estimator)
    merged = {**base, **options}
    return name + (":" + ",".join(f"{k}={v}" for k, v in merged.items()) if merged else "")


def _finite(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    return v[np.isfinite(v)]


def _stat(values: np.ndarray, fn: Callable[[np.ndarray], float]) -> dict[str, Any]:
    if len(values) == 0:
        return {"value": math.nan, "ci95": [math.nan, math.nan]}
    return {"value": float(fn(values)), "ci95": list(bootstrap_ci(values, fn))}


def point_summary(run: Run) -> dict[str, Any]:
    """One point of a curve, from its run (see the module doc)."""
    s = run.summary
    entry: dict[str, Any] = {
        "estimator": s.estimator,
        "episodes": s.episodes,
        "successes": s.successes,
        "success_rate": s.success_rate,
        "success_ci95": list(s.success_ci95),
    }
    for name, key in ERRORS.items():
        values = _finite(run.target_errors(key))
        entry[name] = {
            "mean": _stat(values, np.mean),
            "median": _stat(values, np.median),
            "failed": s.episodes - len(values),
        }
    est, shares = [], []
    for r in run.records:
        if r.timing.get("estimate_s") is not None:
            est.append(r.timing["estimate_s"])
            if r.timing.get("episode_s"):
                shares.append(r.timing["estimate_s"] / r.timing["episode_s"])
    entry["estimate_s"] = float(np.median(est)) if est else math.nan
    entry["episode_share"] = float(np.median(shares)) if shares else math.nan
    return entry


def against(point: Mapping[str, Any], reference: Mapping[str, Any]) -> dict[str, bool]:
    """Whether ``point``'s success and mean target errors lie inside ``reference``'s intervals
    (a success at least the reference's also counts: better is never outside)."""
    out = {"success": point["success_rate"] >= reference["success_ci95"][0]}
    for name in ERRORS:
        value, upper = point[name]["mean"]["value"], reference[name]["mean"]["ci95"][1]
        if math.isfinite(value) and math.isfinite(upper):  # errors no record of either measured are not compared
            out[name] = value <= upper
    return out


def run_curve(
    task: str,
    estimator: str,
    axes: Sequence[tuple[str, Sequence[Any]]],
    out: Path,
    episodes: int = 50,
    seed: int = 0,
    split: str = "test",
    asset: str | None = None,
    workers: int = 0,
    reference: Mapping[str, Any] | None = None,
    on_point: Callable[[str, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run (or resume) the curve of ``estimator`` over ``axes`` on ``task`` into ``out``; returns
    the task's entry of ``out/curve.json`` (which it also writes)."""
    points = grid(axes)
    if reference is not None and dict(reference) not in points:
        points.append(dict(reference))
    entries: dict[str, dict[str, Any]] = {}
    for options in points:
        name = point_name(options)
        config = EvalConfig(task, point_spec(estimator, options), episodes, seed, split=split, asset=asset)
        run_eval(config, out / task / name, workers=workers)
        entries[name] = {"options": dict(options), **point_summary(load_run(out / task / name))}
        if on_point:
            on_point(name, entries[name])
    if reference is not None:
        ref = entries[point_name(reference)]
        for entry in entries.values():
            entry["within_reference"] = against(entry, ref)
    result: dict[str, Any] = {
        "estimator": estimator,
        "episodes": episodes,
        "seed": seed,
        "split": split if asset is None else None,
        "asset": EvalConfig(task, estimator, asset=asset).asset if asset else None,
        "reference": point_name(reference) if reference is not None else None,
        "points": entries,
    }
    path = out / "curve.json"
    data = read_json(path) if path.exists() else {}
    data[task] = result
    write_json_atomic(path, data)
    return result


def _fmt(stat: Mapping[str, Any], digits: int) -> str:
    lo, hi = stat["ci95"]
    return f"{stat['value']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def to_markdown(task: str, curve: Mapping[str, Any]) -> str:
    """A table of one task's curve: a row per point."""
    where = f"split {curve['split']}" if curve.get("split") else f"objects {curve['asset']}"
    lines = [
        f"### {task}: {curve['estimator']}, {curve['episodes']} episodes, seed {curve['seed']}, {where}",
        "",
        "| point | success [95 % CI] | target rot deg, mean [CI] | median [CI] | target trans m, mean [CI] "
        "| median [CI] | failed | estimate s | share of episode |"
        + (" inside reference |" if curve.get("reference") else ""),
        "|---|---|---|---|---|---|---|---|---|" + ("---|" if curve.get("reference") else ""),
    ]
    for name, p in curve["points"].items():
        lo, hi = p["success_ci95"]
        row = (
            f"| {name} | {p['successes']}/{p['episodes']} [{lo:.2f}, {hi:.2f}] | {_fmt(p['rot_deg']['mean'], 2)} "
            f"| {_fmt(p['rot_deg']['median'], 2)} | {_fmt(p['trans_m']['mean'], 4)} | {_fmt(p['trans_m']['median'], 4)} "
            f"| {_fmt(p['front_m']['mean'], 4) if 'front_m' in p else '-'} "
            f"| {max(p['rot_deg']['failed'], p['trans_m']['failed'])} | {p['estimate_s']:.3f} | {p['episode_share']:.1%} |"
        )
        if curve.get("reference"):
            inside = p.get("within_reference", {})
            row += (
                " "
                + (
                    "yes"
                    if inside and all(inside.values())
                    else "no: " + ", ".join(k for k, v in inside.items() if not v)
                )
                + " |"
            )
        lines.append(row)
    return "\n".join(lines)


def plot(data: Mapping[str, Mapping[str, Any]], path: Path) -> Path:
    """``path``: per task, success and mean target rotation error against estimate time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for task, curve in data.items():
        pts = list(curve["points"].items())
        xs = [p["estimate_s"] for _, p in pts]
        for ax, ys, err in (
            (axes[0], [p["success_rate"] for _, p in pts], [p["success_ci95"] for _, p in pts]),
            (axes[1], [p["rot_deg"]["mean"]["value"] for _, p in pts], [p["rot_deg"]["mean"]["ci95"] for _, p in pts]),
        ):
            lo = [y - e[0] for y, e in zip(ys, err, strict=True)]
            hi = [e[1] - y for y, e in zip(ys, err, strict=True)]
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=f"{task} ({curve['estimator']})")
            for (name, _), x, y in zip(pts, xs, ys, strict=True):
                ax.annotate(name, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
    axes[0].set_ylabel("success (95 % CI)")
    axes[1].set_ylabel("target rotation error, mean (deg, 95 % CI)")
    for ax in axes:
        ax.set_xlabel("estimate time, median (s)")
        ax.set_xscale("log")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _cmd_curve(args: Any) -> int:
    axes = parse_vary(args.vary)
    reference = None
    if args.reference:
        ((key, values),) = parse_vary([args.reference])
        if len(values) != 1:
            raise RegistryError(f"--reference {args.reference!r}: one value, OPTION=V")
        reference = {key: values[0]}
    if args.asset is not None and len(args.task) != 1:
        raise RegistryError("--asset holds objects of one category: give the one --task that opens them")
    out = Path(args.out)
    for task in args.task:
        result = run_curve(
            task,
            args.estimator,
            axes,
            out,
            args.episodes,
            args.seed,
            args.split,
            args.asset,
            args.workers,
            reference,
            on_point=lambda n, e: print(
                f"{n}: {e['successes']}/{e['episodes']}, estimate {e['estimate_s']:.3f} s", flush=True
            ),
        )
        print(to_markdown(task, result) + "\n")
    everything = read_json(out / "curve.json")  # this call's tasks and those of earlier calls into OUT
    plot(everything, out / "curve.png")
    (out / "curve.md").write_text("\n\n".join(to_markdown(t, c) for t, c in everything.items()) + "\n")
    print(f"wrote {out}/curve.json, curve.md, curve.png")
    return 0


def register(subparsers: Any) -> None:
    """Add ``curve`` to an ``argparse`` subparsers action."""
    p = subparsers.add_parser(
        "curve",
        help="speed/accuracy curve: one estimator over a grid of its options, on the same seeds",
        description="Each point of the grid (the product of the --vary options) is an apeloop eval run in "
        "OUT/<task>/<point>/ (resumable); OUT/curve.json, curve.md and curve.png hold success (Wilson interval), "
        "the target's mean and median errors (bootstrap intervals), the estimate's time and its share of an episode.",
    )
    p.add_argument("--task", nargs="+", required=True, help="registered task ids")
    p.add_argument("--estimator", required=True, help="the estimator spec the points start from, e.g. dicart")
    p.add_argument(
        "--vary", action="append", required=True, help="OPTION=V1,V2,... of the estimator (repeat for a grid)"
    )
    p.add_argument("--reference", default=None, help="OPTION=V: the point the others are checked against")
    p.add_argument("--episodes", type=int, default=50, help="episodes per point (default 50)")
    p.add_argument("--seed", type=int, default=0, help="run seed, the same episodes at every point (default 0)")
    p.add_argument("--split", default="test", help="procedural split (default test)")
    p.add_argument("--asset", default=None, help="a user object or collection instead of the split (one --task)")
    p.add_argument("--workers", type=int, default=0, help="worker processes per run (0: in this process)")
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=_cmd_curve)
