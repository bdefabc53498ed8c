"""``apeloop report``: a markdown report with PNG plots, read only from results directories."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from harness.analysis.compare import CompareError, compare_runs, run_label, scene_of, to_markdown
from harness.analysis.objects import against_oracle_markdown, failure_words, objects_markdown
from harness.analysis.sweep import ERROR_OF_KIND, predict_success
from harness.eval.jsonfiles import read_json
from harness.eval.records import Run
from harness.eval.rundir import load_run

VIS_BINS = ((0.0, 0.4), (0.4, 0.8), (0.8, 1.0001))


def _failure_counts(counts: Any) -> str:
    """Failure classes as ``missed_grasp 2, timeout 1``, most first (``-`` for none)."""
    return failure_words(dict(sorted(dict(counts or {}).items(), key=lambda kv: (-kv[1], kv[0]))))


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else ("inf" if x == math.inf else f"{x:.4g}")


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def _success_plot(runs: list[Run], out: Path) -> str:
    tasks = list(dict.fromkeys(r.summary.task for r in runs))
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(runs)), 4))
    rates = [r.summary.success_rate for r in runs]
    lo = [max(0.0, r.summary.success_rate - r.summary.success_ci95[0]) for r in runs]
    hi = [max(0.0, r.summary.success_ci95[1] - r.summary.success_rate) for r in runs]
    ax.bar(
        range(len(runs)),
        rates,
        yerr=[lo, hi],
        capsize=4,
        color=[f"C{tasks.index(r.summary.task) % 10}" for r in runs],  # one colour per task
    )
    ax.set_xticks(
        range(len(runs)), [f"{r.summary.task}\n{run_label(r)}" for r in runs], rotation=60, ha="right", fontsize=7
    )
    ax.set_ylabel("success rate (Wilson 95 %)")
    ax.set_ylim(0, 1.05)
    return _save(fig, out / "success.png")


def _error_plots(runs: list[Run], out: Path) -> list[str]:
    names = []
    for task in sorted({r.summary.task for r in runs}):
        sub = [r for r in runs if r.summary.task == task]
        parts = list(sub[0].summary.per_part)
        fig, axes = plt.subplots(1, 2, figsize=(12, 4))
        for ax, key, unit in zip(axes, ("translation_error_m", "rotation_error_deg"), ("m", "deg"), strict=True):
            data, labels = [], []
            for r in sub:
                for p in parts:
                    vals = [getattr(e.errors.parts[p], key) for e in r.records if e.errors and p in e.errors.parts]
                    data.append(vals or [math.nan])
                    labels.append(f"{run_label(r)}\n{p}")
            ax.boxplot(data, showfliers=False)
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=70, fontsize=6)
            ax.set_ylabel(f"{key.split('_')[0]} error ({unit})")
        fig.suptitle(f"{task}: per-part errors (valid estimates)")
        names.append(_save(fig, out / f"errors_{task}.png"))
    return names


def _success_vs_error(runs: list[Run], out: Path) -> list[str]:
    names = []
    for task in sorted({r.summary.task for r in runs}):
        sub = [r for r in runs if r.summary.task == task]
        fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
        rng = np.random.default_rng(0)
        for ax, key in zip(axes, ("translation_error_m", "rotation_error_deg", "axis_angle_error_deg"), strict=True):
            plotted = 0
            for i, r in enumerate(sub):
                xs = np.array(r.target_errors(key))
                ys = np.array([1.0 if e.success else 0.0 for e in r.records]) + rng.uniform(-0.08, 0.08, len(xs))
                ok = np.isfinite(xs)
                plotted += int(ok.sum())
                ax.scatter(np.maximum(xs[ok], 1e-4), ys[ok], s=8, alpha=0.6, label=run_label(r), color=f"C{i}")
            if plotted:  # no episode with an estimate (every one failed): nothing to scale
                ax.set_xscale("log")
            ax.set_yticks([0, 1], ["failed", "opened"])
            ax.set_xlabel(f"target {key}")
        axes[0].legend(fontsize=6)
        fig.suptitle(f"{task}: success against the estimate's error on the target part")
        names.append(_save(fig, out / f"success_vs_error_{task}.png"))
    return names


def _failures(runs: list[Run], out: Path) -> str:
    classes = sorted({c for r in runs for c in r.summary.failures})
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(runs)), 4))
    bottom = np.zeros(len(runs))
    for i, c in enumerate(classes):
        vals = np.array([r.summary.failures.get(c, 0) / max(r.summary.episodes, 1) for r in runs])
        ax.bar(range(len(runs)), vals, bottom=bottom, label=c, color=f"C{i}")
        bottom += vals
    ax.set_xticks(
        range(len(runs)), [f"{r.summary.task}\n{run_label(r)}" for r in runs], rotation=60, ha="right", fontsize=7
    )
    ax.set_ylabel("share of episodes")
    if classes:
        ax.legend(fontsize=7)
    return _save(fig, out / "failures.png")


def visibility_breakdown(run: Run) -> list[dict[str, Any]]:
    """Success by the target part's visible ratio, in the bins 0-40, 40-80, 80-100 %."""
    rows = []
    for lo, hi in VIS_BINS:
        eps = [e for e in run.records if lo <= (e.visible_ratio or {}).get(e.target_part or "", -1) < hi]
        rows.append(
            {
                "bin": f"{int(lo * 100)}-{min(int(hi * 100), 100)} %",
                "episodes": len(eps),
                "success_rate": float(np.mean([e.success for e in eps])) if eps else None,
            }
        )
    return rows


def _tolerance(sweeps: dict[str, Any], runs: list[Run], out: Path) -> tuple[list[str], list[str]]:
    names, lines = [], []
    for task, data in sweeps.items():
        curves = data["curves"]
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
        for ax, kind in zip(axes, ("rot_deg", "trans_m", "axis_deg"), strict=True):
            xs = [p["level"] for p in curves[kind]]
            ys = [p["success_rate"] for p in curves[kind]]
            lo = [max(0.0, p["success_rate"] - p["ci95"][0]) for p in curves[kind]]
            hi = [max(0.0, p["ci95"][1] - p["success_rate"]) for p in curves[kind]]
            ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label="noisy oracle")
            for r in (r for r in runs if r.summary.task == task):
                e = r.median_target_error(ERROR_OF_KIND[kind])
                if math.isfinite(e) and e <= xs[-1] * 1.5 and not r.summary.estimator.startswith("noisy-oracle"):
                    ax.scatter([e], [r.summary.success_rate], marker="*", s=90, label=run_label(r))
            ax.set_xlabel(f"injected {kind}")
            ax.set_ylabel("success rate")
            ax.set_ylim(-0.02, 1.05)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{task}: tolerance curves ({data['episodes']} episodes per point)")
        names.append(_save(fig, out / f"tolerance_{task}.png"))
        comb = ", ".join(f"{tuple(p['level'])}: {p['success_rate']:.2f}" for p in curves["combined"])
        lines.append(f"- {task}, all three together (rot_deg, trans_m, axis_deg): {comb}")
        for r in (r for r in runs if r.summary.task == task):
            swept = f"asset {data['asset']}" if data.get("asset") else "split test"
            caveat = "" if scene_of(r) == swept else f" (the curves are of {swept}, not of this run's objects)"
            lines.append(
                f"- {task} / {run_label(r)}: predicted {predict_success(curves, r):.2f}, "
                f"measured {r.summary.success_rate:.2f}{caveat}"
            )
    return names, lines


def write_report(run_dirs: list[Path], out: Path, sweep_dirs: list[Path] | None = None) -> Path:
    """Write ``out/report.md`` and its plots from the given results (and sweep) directories."""
    runs = [load_run(d) for d in run_dirs]
    out.mkdir(parents=True, exist_ok=True)
    sweeps: dict[str, Any] = {}
    for d in sweep_dirs or []:
        sweeps.update(read_json(Path(d) / "sweep.json"))
    md = [
        "# apeloop report",
        "",
        f"{len(runs)} run{'s' * (len(runs) != 1)}. Every number below is read from the runs' results files.",
        "",
        *[f"- note: {line}" for r in runs for line in r.notes],
        *([""] if any(r.notes for r in runs) else []),
        *_success_section(runs, out),
        *objects_markdown(runs),
        *against_oracle_markdown(runs),
        *_errors_section(runs, out),
        *_outcomes_section(runs, out),
        *(_tolerance_section(sweeps, runs, out) if sweeps else []),
        *_paired_section(runs),
    ]
    path = out / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path


def _success_section(runs: list[Run], out: Path) -> list[str]:
    md = [
        "## Success",
        "",
        "| task | objects | estimator | episodes | success | 95 % CI | estimator failures | all parts 5°/5 cm | median estimate s | median episode s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        s = r.summary
        md.append(
            f"| {s.task} | {scene_of(r)} | {run_label(r)} | {s.episodes} | {s.success_rate:.3f} | {s.success_ci95[0]:.3f}-{s.success_ci95[1]:.3f} | "
            f"{s.estimator_failures} | {s.all_parts_5deg_5cm:.2f} | {s.timing['estimate_s']:.4f} | {s.timing['episode_s']:.3f} |"
        )
    return [*md, "", f"![success]({_success_plot(runs, out)})", ""]


def _errors_section(runs: list[Run], out: Path) -> list[str]:
    md = [
        "## Errors per part and joint",
        "",
        "| task | estimator | part | rotation median (deg) | translation median (m) | failed |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        for p, v in r.summary.per_part.items():
            rot, tra = v["rotation_error_deg"], v["translation_error_m"]
            md.append(
                f"| {r.summary.task} | {run_label(r)} | {p} | {_fmt(rot.median)} | {_fmt(tra.median)} | {rot.failed} |"
            )
    md += [
        "",
        "| task | estimator | joint | axis angle median (deg) | axis distance median (m) | state error median |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        for j, v in r.summary.per_joint.items():
            md.append(
                f"| {r.summary.task} | {run_label(r)} | {j} | {_fmt(v['axis_angle_error_deg'].median)} | {_fmt(v['axis_distance_error_m'].median)} | {_fmt(v['state_error'].median)} |"
            )
    md += [""] + [f"![errors]({n})" for n in _error_plots(runs, out)]
    md += [
        "",
        "## Success against error",
        "",
        "Each dot is an episode: how far off the estimate of the target part was, and whether the part opened.",
        "",
    ]
    return md + [f"![success vs error]({n})" for n in _success_vs_error(runs, out)]


def _outcomes_section(runs: list[Run], out: Path) -> list[str]:
    """Failure classes, success by the target's visibility, and timings."""
    md = [
        "",
        "## Failure classes",
        "",
        f"![failures]({_failures(runs, out)})",
        "",
        "| task | estimator | failures |",
        "|---|---|---|",
    ]
    md += [f"| {r.summary.task} | {run_label(r)} | {_failure_counts(r.summary.failures)} |" for r in runs]
    md += [
        "",
        "## Success by visible ratio of the target part",
        "",
        "| task | estimator | 0-40 % | 40-80 % | 80-100 % |",
        "|---|---|---|---|---|",
    ]
    for r in runs:
        cells = [
            ("n/a" if b["success_rate"] is None else f"{b['success_rate']:.2f} (n={b['episodes']})")
            for b in visibility_breakdown(r)
        ]
        md.append(f"| {r.summary.task} | {run_label(r)} | " + " | ".join(cells) + " |")
    md += [
        "",
        "## Timing (medians, s)",
        "",
        "| task | estimator | estimate | policy | simulation | episode |",
        "|---|---|---|---|---|---|",
    ]
    return md + [
        f"| {r.summary.task} | {run_label(r)} | "
        + " | ".join(f"{r.summary.timing[k]:.4f}" for k in ("estimate_s", "policy_s", "sim_s", "episode_s"))
        + " |"
        for r in runs
    ]


def _tolerance_section(sweeps: dict[str, Any], runs: list[Run], out: Path) -> list[str]:
    names, lines = _tolerance(sweeps, runs, out)
    return [
        "",
        "## Tolerance curves",
        "",
        "Success of the noisy oracle against injected error; stars are the runs' measured median target errors.",
        "",
        *[f"![tolerance]({n})" for n in names],
        "",
        "Predicted (from the curves) against measured success:",
        "",
        *lines,
    ]


def _paired_section(runs: list[Run]) -> list[str]:
    md: list[str] = []
    for task, scene in sorted({(r.summary.task, scene_of(r)) for r in runs}):
        sub = [r for r in runs if r.summary.task == task and scene_of(r) == scene]
        if len(sub) >= 2:
            md += ["", f"## Paired comparison on {task}, {scene} (first run against each)", ""]
            try:
                md.append(to_markdown(compare_runs(sub)).split("\n", 2)[2])
            except CompareError as exc:
                md.append(f"Not paired: {exc}")
    return md
