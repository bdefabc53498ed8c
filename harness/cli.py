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
import sys
from pathlib import Path
from typing import Any

from harness.contract.errors import ApeloopError
from harness.contract.registry import COMMANDS, TASKS


def _cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from harness.eval.config import PRESETS, EvalConfig, RunError, parse_shard
    from harness.eval.records import EpisodeRecord
    from harness.eval.runner import run_eval
    from harness.eval.tracking import RunTracker, parse_report_to

    report_to = parse_report_to(args.report_to)  # an unknown tracker fails here, before anything runs
    if args.preset not in PRESETS:
        raise RunError(f"unknown preset {args.preset!r}; choose one of {sorted(PRESETS)}")
    preset = PRESETS[args.preset]
    episodes = args.episodes if args.episodes is not None else preset["episodes"]
    seed = args.seed if args.seed is not None else preset["seed"]
    shard = parse_shard(args.shard) if args.shard is not None else None
    config = EvalConfig(
        args.task,
        args.estimator,
        episodes,
        seed,
        args.split,
        args.depth_noise,
        asset=args.asset,
        policy=args.policy,
        episode_timeout=args.episode_timeout,
        estimator_timeout=args.estimator_timeout,
        estimator_python=args.estimator_python,
        viewpoint=args.viewpoint,
        shard=shard,
    )
    desc = f"{args.task} {args.estimator}" + (f" shard {shard}" if shard else "")
    bar: Any = None  # shown from the first episode on: a run refused by its checks prints one line
    wins = 0

    def note(line: str) -> None:
        print(f"apeloop eval: note: {line}", file=sys.stderr)

    def warn(line: str) -> None:
        print(f"apeloop eval: warning: {line}", file=sys.stderr)

    tracker = RunTracker(report_to, Path(args.out), config, args.report_project, warn, note)

    def on_episode(record: EpisodeRecord, done: int, total: int) -> None:
        nonlocal wins, bar
        wins += record.success
        if bar is None:
            bar = tqdm(total=total, desc=desc, unit="ep", disable=args.quiet)
        bar.n = done
        bar.set_postfix(success=f"{wins}/{done}", last=record.failure or "ok", refresh=False)
        bar.refresh()
        tracker.episode(record)  # mirrors the record just appended; never raises

    with tracker:  # a run that raises closes the trackers as stopped
        summary = run_eval(
            config,
            Path(args.out),
            on_episode,
            workers=args.workers,
            rerun=args.rerun,
            on_note=note,
            retry=[c.strip() for c in args.retry.split(",") if c.strip()] if args.retry else (),
            backend=args.backend,
            address=args.address,
        )
        if bar is not None:
            bar.close()
        tracker.finish()
    lo, hi = summary.success_ci95
    print(
        f"{desc}: success {summary.successes}/{summary.episodes}"
        f" = {summary.success_rate:.3f} (95% CI {lo:.3f}-{hi:.3f}); failures {dict(summary.failures)}; wrote {args.out}"
    )
    return 0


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


def _cmd_sweep(args: argparse.Namespace) -> int:
    from harness.analysis.sweep import run_sweep
    from harness.eval.config import RunError
    from harness.eval.factory import category_tasks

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
    p = sub.add_parser("eval", help="closed-loop evaluation of an estimator on a task")
    p.add_argument("--task", required=True, help=f"a registered task: {', '.join(TASKS.names())}")
    p.add_argument(
        "--estimator", required=True, help="spec NAME[:key=value,...], e.g. oracle, noisy-oracle:trans_m=0.05"
    )
    p.add_argument("--policy", default="grasp-pull", help="policy spec NAME[:key=value,...] (default grasp-pull)")
    p.add_argument(
        "--preset", default="full", help="episode count and seed: full (100 episodes, seed 0) or ci (6, seed 0)"
    )
    p.add_argument("--episodes", type=int, default=None, help="overrides the preset")
    p.add_argument("--seed", type=int, default=None, help="overrides the preset")
    p.add_argument(
        "--split", default="test", help="procedural instances: train, val, test, or a family's (varied/test: drawers)"
    )
    p.add_argument("--depth-noise", default="none", help="sensor model of the depth camera: none or realistic")
    p.add_argument(
        "--viewpoint",
        default="rig",
        help="camera: rig (fixed to the robot's table, default) or wide (around the object, for estimator benchmarks)",
    )
    p.add_argument(
        "--asset",
        default=None,
        help="evaluate on your own URDF directory (PartNet-Mobility layout + apeloop.json), or on a directory of "
        "them (each episode draws one object from its seed; the report breaks results down per object)",
    )
    p.add_argument("--out", required=True, help="the run's directory (created; rerun to resume)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--workers", type=int, default=1, help="worker processes, each watched per episode (0: in-process)")
    p.add_argument(
        "--backend",
        default="mp",
        help="where the workers run: mp (processes on this machine, default) or ray (Ray actors; needs apeloop[ray])",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --backend ray: the Ray cluster to join, HEAD:6379 (default: a local one of --workers CPUs)",
    )
    p.add_argument(
        "--episode-timeout",
        type=float,
        default=120.0,
        help="watchdog per episode in a worker, seconds (start-up excluded)",
    )
    p.add_argument(
        "--estimator-timeout", type=float, default=60.0, help="limit per estimate, seconds (estimator_timeout beyond)"
    )
    p.add_argument(
        "--estimator-python", default=None, help="run the estimator's process with this Python (your own environment)"
    )
    p.add_argument(
        "--retry",
        default=None,
        help="comma-separated failure classes to run again, e.g. worker_timeout,worker_crashed (earlier attempts kept)",
    )
    p.add_argument("--rerun", action="store_true", help="write one rerun recording per episode to OUT/rerun/")
    p.add_argument(
        "--report-to",
        action="append",
        default=None,
        metavar="TRACKER",
        help="also mirror the run to wandb and/or tensorboard (comma-separated or repeated; needs apeloop[tracking]);"
        " a tracker that fails is one warning, never a failed run",
    )
    p.add_argument("--report-project", default=None, help="the wandb project (default: $WANDB_PROJECT, else apeloop)")
    p.add_argument(
        "--shard",
        default=None,
        metavar="I/N",
        help="run only shard I of N (0 <= I < N): the episodes i with i mod N == I, for a job array; "
        "join the N shard directories with apeloop merge",
    )
    p.set_defaults(func=_cmd_eval)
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
    p = sub.add_parser("compare", help="paired comparison of runs on the same seeds (exact McNemar)")
    p.add_argument("dirs", nargs="+", help="the first run is compared with each of the others")
    p.add_argument("--json", default=None, help="also write the comparison as JSON")
    p.set_defaults(func=_cmd_compare)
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
    p = sub.add_parser("check", help="regression gate: exit 1 when success drops or errors grow beyond sampling noise")
    p.add_argument("dir", help="the run to gate (apeloop eval --out)")
    p.add_argument("--baseline", required=True, help="the baseline JSON file (written by --write-baseline)")
    p.add_argument(
        "--rel-tol", type=float, default=0.10, help="allowed growth of a median target error (default 0.10, +10 %%)"
    )
    p.add_argument("--write-baseline", action="store_true", help="write DIR's results as the baseline instead")
    p.set_defaults(func=_cmd_check)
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
