"""``apeloop eval``: the closed-loop evaluation, its options and its progress line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from harness.contract.registry import TASKS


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


def add_eval(sub: argparse._SubParsersAction) -> None:
    """``eval``: the closed-loop evaluation."""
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
        "--split",
        default="test",
        help="procedural instances: train, val, test, or a family's (varied/test; the task's category kit names its families)",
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
