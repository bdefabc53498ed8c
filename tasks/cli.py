"""The tasks' ``apeloop`` subcommands: ``demo``, ``bench-tasks`` and ``asset import|check``.

:func:`register` is the ``tasks`` entry of the ``apeloop.commands`` entry-point group. Importing
this module is cheap: ManiSkill and torch load only when a command runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tasks import asset_cli


def _cmd_demo(args: argparse.Namespace) -> int:
    from tasks import demo

    summary = demo.run(Path(args.out), episodes=args.episodes, seed=args.seed)
    for tid, records in summary.items():
        for r in records:
            print(
                f"{tid} seed={r['seed']} {r['instance']} target={r['target_part']} pixels={r['object_pixels']} visible={r['visible_ratio']}"
            )
    print(f"wrote {args.out}/summary.json and depth images")
    return 0


def _cmd_bench_tasks(args: argparse.Namespace) -> int:
    from tasks import bench

    results = bench.run(resets=args.resets, steps=args.steps, repeats=args.repeats)
    print(bench.format_table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def register(subparsers: Any) -> None:
    """Add ``demo``, ``bench-tasks`` and ``asset`` (:mod:`tasks.asset_cli`) to an ``argparse``
    subparsers action.

    Each subcommand sets ``func``: it takes the parsed :class:`argparse.Namespace` and returns
    the exit status.
    """
    p = subparsers.add_parser("demo", help="render seeded episodes of every task: depth, labels, ground truth")
    p.add_argument("--out", default="runs/demo")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)
    p = subparsers.add_parser(
        "bench-tasks", help="reset+render time and control steps/s beside ManiSkill's PushCube-v1"
    )
    p.add_argument("--resets", type=int, default=5)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.set_defaults(func=_cmd_bench_tasks)
    asset_cli.register(subparsers)
