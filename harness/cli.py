"""The ``apeloop`` command line: a thin host over the harness and the commands packages register.

Exit status, for every command: 0 done (for ``check``: passed), 1 a regression found
(``check``), 2 bad input or an environment error, reported as one line on stderr.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from harness.contract.errors import ApeloopError
from harness.contract.registry import COMMANDS
from harness.eval_command import add_eval


def _cmd_merge(args: argparse.Namespace) -> int:
    from harness.eval.merge import merge_shards

    summary = merge_shards(
        args.dirs,
        Path(args.out),
        allow_incomplete=args.allow_incomplete,
        on_note=lambda line: print(f"apeloop merge: note: {line}", file=sys.stderr),
    )
    missing = summary.provenance.get("missing_seeds", [])
    lo, hi = summary.success_ci95
    n = len(args.dirs)
    print(
        f"{summary.task} {summary.estimator}: merged {n} shard{'s' * (n != 1)}, success {summary.successes}/"
        f"{summary.episodes} = {summary.success_rate:.3f} (95% CI {lo:.3f}-{hi:.3f})"
        + (f"; INCOMPLETE, {len(missing)} seeds missing" if missing else "")
        + f"; wrote {args.out}"
    )
    return 0


def _load_runs(command: str, dirs: list[str]) -> list[Any]:
    """Load results directories, telling on stderr what reading them dropped."""
    from harness.eval.rundir import load_run

    runs = [load_run(d) for d in dirs]
    for run in runs:
        for line in run.notes:
            print(f"apeloop {command}: note: {line}", file=sys.stderr)
    return runs


def _cmd_report(args: argparse.Namespace) -> int:
    from harness.analysis.report import write_report

    runs = [Path(d) for d in args.dirs if not (Path(d) / "sweep.json").exists()]
    sweeps = [Path(d) for d in args.dirs if (Path(d) / "sweep.json").exists()]
    path = write_report(runs, Path(args.out), sweeps)
    print(f"wrote {path}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from harness.analysis.compare import compare_runs, to_markdown

    result = compare_runs(_load_runs("compare", args.dirs))
    print(to_markdown(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def _cmd_results(args: argparse.Namespace) -> int:
    from harness.analysis.results import require_run_dirs, write_results_page

    require_run_dirs(args.dirs)
    runs = _load_runs("results", args.dirs)
    command = shlex.join(
        ["apeloop", "results", *args.dirs, "--out", args.out, *(["--title", args.title] if args.title else [])]
    )
    path = write_results_page(runs, Path(args.out), command, title=args.title)
    print(f"wrote {path} ({len(runs)} run{'s' * (len(runs) != 1)})")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from harness.eval.config import RunError
    from harness.eval.factory import category_tasks
    from harness.eval.sweep import run_sweep

    tasks = args.task or category_tasks()
    if args.asset is not None and len(tasks) != 1:
        raise RunError("--asset holds objects of one category: give the one --task that opens them")
    for task in tasks:
        run_sweep(
            task,
            Path(args.out),
            args.episodes,
            args.seed,
            workers=args.workers,
            on_point=lambda n, e: print(f"{n}: {e['success_rate']:.2f}", flush=True),
            asset=args.asset,
        )
    print(f"wrote {args.out}/sweep.json")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from harness.analysis.gate import Baseline, check, make_baseline
    from harness.eval.jsonfiles import read_json
    from harness.eval.rundir import write_json_atomic

    (run,) = _load_runs("check", [args.dir])
    if args.write_baseline:
        write_json_atomic(Path(args.baseline), make_baseline(run))
        print(f"wrote baseline {args.baseline}")
        return 0
    baseline = Baseline.from_dict(read_json(Path(args.baseline)), args.baseline)
    violations = check(run, baseline, rel_tol=args.rel_tol)
    for v in violations:
        print(f"REGRESSION {v}")
    if violations:
        return 1
    print(f"ok: {run.label} within the baseline's tolerances ({run.summary.successes}/{run.summary.episodes} opened)")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    from harness.contract import registry

    reg = getattr(registry, args.kind.upper())
    for name in reg.names():
        if args.kind == "categories":
            spec = reg.get(name)
            print(f"{name}\t{spec.task_id}\t{' '.join(spec.parts)}\t{spec.joint_type}")
        else:
            print(name)
    return 0


def _cmd_bench_isolation(args: argparse.Namespace) -> int:
    from harness.eval.isolation import bench_overhead

    r = bench_overhead(args.estimates, args.python)
    print(
        f"isolation overhead: {r['overhead_ms']:.2f} ms per estimate, median of {args.estimates}"
        f" (dummy estimator, 1024 points, 320x240 depth: {r['isolated_ms']:.2f} ms in its own process,"
        f" {r['in_process_ms']:.2f} ms in process)"
    )
    return 0


def _add_core_commands(sub: argparse._SubParsersAction) -> None:
    for add in (add_eval, _add_results, _add_sweep, _add_tools):
        add(sub)


def _add_results(sub: argparse._SubParsersAction) -> None:
    """Commands that read and join runs: ``merge``, ``report``, ``results``, ``compare``, ``check``."""
    p = sub.add_parser("merge", help="join the shard directories of a run (eval --shard I/N) into one run directory")
    p.add_argument("dirs", nargs="+", metavar="SHARD_DIR")
    p.add_argument("--out", required=True, help="the merged run's directory (new or empty)")
    p.add_argument(
        "--allow-incomplete",
        action="store_true",
        help="merge even with episodes missing (summary.json lists them as missing_seeds; eval resumes them)",
    )
    p.set_defaults(func=_cmd_merge)
    p = sub.add_parser("report", help="report.md with plots from results (and sweep) directories")
    p.add_argument("dirs", nargs="+", help="run directories (apeloop eval --out), and sweep directories")
    p.add_argument("--out", default="runs/report", help="where report.md and its plots go (default runs/report)")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser(
        "results",
        help="a results page (markdown) generated from run directories: dated, with the runs' git revision",
    )
    p.add_argument("dirs", nargs="+", metavar="RUN_DIR", help="run directories (apeloop eval --out)")
    p.add_argument("--out", required=True, metavar="FILE.md", help="the page to write")
    p.add_argument("--title", default=None, help="the page's title (default 'apeloop results')")
    p.set_defaults(func=_cmd_results)
    p = sub.add_parser("compare", help="paired comparison of runs on the same seeds (exact McNemar)")
    p.add_argument("dirs", nargs="+", help="the first run is compared with each of the others")
    p.add_argument("--json", default=None, help="also write the comparison as JSON")
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("check", help="regression gate: exit 1 when success drops or errors grow beyond sampling noise")
    p.add_argument("dir", help="the run to gate (apeloop eval --out)")
    p.add_argument("--baseline", required=True, help="the baseline JSON file (written by --write-baseline)")
    p.add_argument(
        "--rel-tol", type=float, default=0.10, help="allowed growth of a median target error (default 0.10, +10 %%)"
    )
    p.add_argument("--write-baseline", action="store_true", help="write DIR's results as the baseline instead")
    p.set_defaults(func=_cmd_check)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    """``sweep``: the tolerance curves."""
    p = sub.add_parser(
        "sweep",
        help="tolerance curves: the noisy oracle over a grid of injected errors",
        description="Runs the noisy oracle at 5 levels each of rotation (0-30 deg), translation (0-0.05 m) "
        "and axis (0-30 deg) error, and at 4 levels of all three together, on the same seeds: 19 runs of "
        "--episodes each per task (about 2 minutes a task at 20 episodes on one core); resumable.",
    )
    p.add_argument(
        "--task", nargs="+", default=None, help="tasks to sweep (default: the task of every registered category)"
    )
    p.add_argument("--episodes", type=int, default=20, help="episodes per grid point (default 20)")
    p.add_argument("--seed", type=int, default=0, help="run seed, the same episodes at every point (default 0)")
    p.add_argument("--workers", type=int, default=0, help="worker processes per run (0: in this process)")
    p.add_argument("--asset", default=None, help="sweep on these user objects (an object or a collection; one --task)")
    p.add_argument(
        "--out",
        default="runs/sweep",
        help="output directory: DIR/<task>/<kind>_<level>/ and DIR/sweep.json (default runs/sweep)",
    )
    p.set_defaults(func=_cmd_sweep)


def _add_tools(sub: argparse._SubParsersAction) -> None:
    """``list`` and ``bench-isolation``."""
    p = sub.add_parser("list", help="what is registered: tasks, policies, estimators, categories or commands")
    p.add_argument("kind", choices=["tasks", "policies", "estimators", "categories", "commands"])
    p.set_defaults(func=_cmd_list)
    p = sub.add_parser("bench-isolation", help="time per estimate of an estimator in its own process, minus in process")
    p.add_argument("--estimates", type=int, default=500)
    p.add_argument("--python", default=None, help="the estimator process's Python (default: this one)")
    p.set_defaults(func=_cmd_bench_isolation)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser: the harness's commands, then every registered package's."""
    parser = argparse.ArgumentParser(
        prog="apeloop",
        description="Closed-loop evaluation of articulated pose estimators.",
        epilog="exit status: 0 done or passed, 1 regression found (check), 2 bad input or environment error",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_core_commands(sub)
    for name in COMMANDS.names():
        COMMANDS.get(name)(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``apeloop`` console script. Bad input: one clear line, exit 2."""
    try:
        parser = build_parser()
    except ApeloopError as exc:
        print(f"apeloop: error: {exc}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ApeloopError, OSError) as exc:
        message = " ".join(str(exc).split()) or type(exc).__name__
        print(f"apeloop {args.command}: error: {message}", file=sys.stderr)
        return 2


def run() -> None:
    """The ``apeloop`` console script: :func:`main`, then exit without tearing the interpreter down.

    Everything a command writes is closed and synced before it returns, and the exit handlers
    (logging, trackers, Ray, temporary files) still run; what is skipped is Python's module-by-
    module teardown, 0.7 s of every command once torch and ManiSkill are imported.
    """
    code = main()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe (apeloop ... | head)
            stream.flush()
    os._exit(code)


if __name__ == "__main__":
    run()
