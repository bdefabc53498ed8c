"""The ``apeloop`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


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


def _cmd_eval(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from harness.estimator import make_estimator
    from harness.runner import PRESETS, EvalConfig, run_eval

    if args.preset not in PRESETS:
        raise ValueError(f"unknown preset {args.preset!r}; choose one of {sorted(PRESETS)}")
    preset = PRESETS[args.preset]
    episodes = args.episodes if args.episodes is not None else preset["episodes"]
    seed = args.seed if args.seed is not None else preset["seed"]
    config = EvalConfig(args.task, args.estimator, episodes, seed, args.split, args.depth_noise, asset=args.asset)
    make_estimator(args.estimator)  # fail on a bad spec before any output
    bar = tqdm(total=episodes, desc=f"{args.task} {args.estimator}", unit="ep", disable=args.quiet)
    wins = 0

    def on_episode(record: dict, done: int, total: int) -> None:
        nonlocal wins
        wins += bool(record["success"])
        bar.n = done
        bar.set_postfix(success=f"{wins}/{done}", last=record["failure"] or "ok")
        bar.refresh()

    summary = run_eval(
        config, Path(args.out), on_episode, workers=args.workers, episode_timeout=args.episode_timeout, rerun=args.rerun
    )
    bar.close()
    lo, hi = summary["success_ci95"]
    print(
        f"{summary['task']} {summary['estimator']}: success {summary['successes']}/{summary['episodes']}"
        f" = {summary['success_rate']:.3f} (95% CI {lo:.3f}-{hi:.3f}); failures {summary['failures']}; wrote {args.out}"
    )
    return 0


def _cmd_gen_data(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from dicart.data import GenConfig, generate

    config = GenConfig(args.category, args.split, args.samples, args.shard_size, noise_fraction=args.noise_fraction)
    bar = tqdm(total=config.n_shards, desc=f"gen-data {args.category}/{args.split}", unit="shard")

    def on_shard(done: int, total: int) -> None:
        bar.n = done
        bar.refresh()

    generate(config, Path(args.out), workers=args.workers, on_shard=on_shard)
    bar.close()
    print(f"wrote {config.samples} samples in {config.n_shards} shards to {args.out}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from harness.report import write_report

    runs = [Path(d) for d in args.dirs if not (Path(d) / "sweep.json").exists()]
    sweeps = [Path(d) for d in args.dirs if (Path(d) / "sweep.json").exists()]
    path = write_report(runs, Path(args.out), sweeps)
    print(f"wrote {path}")
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from harness.compare import compare_runs, to_markdown
    from harness.results import load_run

    result = compare_runs([load_run(d) for d in args.dirs])
    print(to_markdown(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from harness.sweep import run_sweep

    for task in args.task:
        run_sweep(
            task,
            Path(args.out),
            args.episodes,
            args.seed,
            workers=args.workers,
            on_point=lambda n, e: print(f"{n}: {e['success_rate']:.2f}", flush=True),
        )
    print(f"wrote {args.out}/sweep.json")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from harness.gate import check, make_baseline
    from harness.results import load_run

    run = load_run(args.dir)
    if args.write_baseline:
        Path(args.baseline).write_text(json.dumps(make_baseline(run), indent=2) + "\n")
        print(f"wrote baseline {args.baseline}")
        return 0
    violations = check(run, json.loads(Path(args.baseline).read_text()), rel_tol=args.rel_tol)
    for v in violations:
        print(f"REGRESSION {v}")
    if violations:
        return 1
    print(
        f"ok: {run.label} within the baseline's tolerances ({run.summary['successes']}/{run.summary['episodes']} opened)"
    )
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    import torch

    from dicart.train import TrainConfig, train

    torch.set_num_threads(args.threads)
    config = TrainConfig(
        args.category,
        epochs=args.epochs,
        batch=args.batch,
        seed=args.seed,
        samples=args.samples,
        normals=args.normals,
        moments=args.moments,
        rot_weight=args.rot_weight,
        memory_points=args.memory_points,
    )
    path = train(config, Path(args.data), Path(args.val), Path(args.out))
    print(f"wrote {path}")
    return 0


def _cmd_bench_dicart(args: argparse.Namespace) -> int:
    import torch

    from dicart import bench

    torch.set_num_threads(args.threads)
    r = bench.run(args.category, args.steps, args.hypotheses, args.repeats, args.checkpoint, args.episodes)
    print(
        f"dicart {r['category']}: {r['steps']} reverse steps, {r['hypotheses']} hypothesis(es): median {r['median_s']:.3f} s (min {r['min_s']:.3f}, max {r['max_s']:.3f}) over {r['repeats']} estimates"
    )
    if r["episodes"]:
        print(
            f"closed loop: median episode {r['median_episode_s']:.3f} s, estimate share {r['median_share']:.1%} (median over {r['episodes']} episodes)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


def _cmd_accuracy(args: argparse.Namespace) -> int:
    from dicart.paper import compare_to_paper, to_markdown
    from harness.results import load_run

    out = []
    for d in args.runs:
        run = load_run(d)
        rows = compare_to_paper(run.summary)
        if not rows:
            print(f"{d}: the paper has no numbers for {run.summary['task']}", file=sys.stderr)
            continue
        print(to_markdown(run.summary, rows) + "\n")
        out.append({"run": str(d), "task": run.summary["task"], "estimator": run.summary["estimator"], "rows": rows})
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``apeloop`` subcommand."""
    parser = argparse.ArgumentParser(
        prog="apeloop", description="Closed-loop evaluation of articulated pose estimators."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="render seeded episodes of every task: depth, labels, ground truth")
    p.add_argument("--out", default="runs/demo")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)
    p = sub.add_parser("eval", help="closed-loop evaluation of an estimator on a task")
    p.add_argument("--task", required=True, help="OpenDrawer-v1 or OpenLaptop-v1")
    p.add_argument(
        "--estimator", required=True, help="spec NAME[:key=value,...], e.g. oracle, noisy-oracle:trans_m=0.05"
    )
    p.add_argument(
        "--preset", default="full", help="episode count and seed: full (100 episodes, seed 0) or ci (6, seed 0)"
    )
    p.add_argument("--episodes", type=int, default=None, help="overrides the preset")
    p.add_argument("--seed", type=int, default=None, help="overrides the preset")
    p.add_argument("--split", default="test")
    p.add_argument("--depth-noise", default="none")
    p.add_argument(
        "--asset", default=None, help="evaluate on your own URDF directory (PartNet-Mobility layout + apeloop.json)"
    )
    p.add_argument("--out", required=True)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--workers", type=int, default=1, help="worker processes, each watched per episode (0: in-process)")
    p.add_argument("--episode-timeout", type=float, default=120.0, help="watchdog limit per episode, seconds")
    p.add_argument("--rerun", action="store_true", help="write one rerun recording per episode to OUT/rerun/")
    p.set_defaults(func=_cmd_eval)
    p = sub.add_parser("report", help="report.md with plots from results (and sweep) directories")
    p.add_argument("dirs", nargs="+")
    p.add_argument("--out", default="runs/report")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("compare", help="paired comparison of runs on the same seeds (exact McNemar)")
    p.add_argument("dirs", nargs="+", help="the first run is compared with each of the others")
    p.add_argument("--json", default=None, help="also write the comparison as JSON")
    p.set_defaults(func=_cmd_compare)
    p = sub.add_parser("sweep", help="tolerance curves: the noisy oracle over a grid of injected errors")
    p.add_argument("--task", nargs="+", default=["OpenDrawer-v1", "OpenLaptop-v1"])
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--out", default="runs/sweep")
    p.set_defaults(func=_cmd_sweep)
    p = sub.add_parser("check", help="regression gate: exit 1 when success drops or errors grow beyond sampling noise")
    p.add_argument("dir")
    p.add_argument("--baseline", required=True)
    p.add_argument("--rel-tol", type=float, default=0.10)
    p.add_argument("--write-baseline", action="store_true", help="write DIR's results as the baseline instead")
    p.set_defaults(func=_cmd_check)
    p = sub.add_parser("gen-data", help="render DICArt training samples from the tasks (sharded, resumable)")
    p.add_argument("--category", required=True, choices=["drawer", "laptop"])
    p.add_argument("--split", default="train", choices=["train", "val", "test"])
    p.add_argument("--samples", type=int, required=True)
    p.add_argument("--shard-size", type=int, default=500)
    p.add_argument("--noise-fraction", type=float, default=0.5, help="share of samples with realistic depth noise")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_gen_data)
    p = sub.add_parser("train", help="train DICArt on generated data (resumes from OUT/last.pt)")
    p.add_argument("--category", required=True, choices=["drawer", "laptop"])
    p.add_argument("--data", required=True, help="gen-data directory of the train split")
    p.add_argument("--val", required=True, help="gen-data directory of the val split")
    p.add_argument("--epochs", type=int, default=60, help="also the length of the cosine learning-rate schedule")
    p.add_argument("--samples", type=int, default=0, help="train on the first N samples (0: all)")
    p.add_argument(
        "--normals",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="feed per-point surface normals to the encoder (--no-normals: coordinates only)",
    )
    p.add_argument(
        "--moments",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="add second-moment pooling of the points (and normals) to the global feature",
    )
    p.add_argument(
        "--rot-weight", type=float, default=1.0, help="weight of an auxiliary camera-frame rotation loss (0: off)"
    )
    p.add_argument("--memory-points", type=int, default=128, help="point features the token denoiser attends to")
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--out", required=True)
    p.set_defaults(func=_cmd_train)
    p = sub.add_parser("bench-dicart", help="median DICArt estimate latency on rendered observations")
    p.add_argument("--category", default="drawer", choices=["drawer", "laptop"])
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--hypotheses", type=int, default=1)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--episodes", type=int, default=10, help="closed-loop episodes for the share of episode time")
    p.add_argument("--json", default=None, help="also write the numbers to this file")
    p.set_defaults(func=_cmd_bench_dicart)
    p = sub.add_parser("accuracy", help="a DICArt run's mean and median errors beside the paper's ArtImage numbers")
    p.add_argument("runs", nargs="+", help="apeloop eval output directories")
    p.add_argument("--json", default=None, help="also write the rows to this file")
    p.set_defaults(func=_cmd_accuracy)
    p = sub.add_parser("bench-tasks", help="reset+render time and control steps/s beside ManiSkill's PushCube-v1")
    p.add_argument("--resets", type=int, default=5)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--json", default=None, help="also write the results to this JSON file")
    p.set_defaults(func=_cmd_bench_tasks)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``apeloop`` console script. Bad input: one clear line, exit 2."""
    from harness.registry import RegistryError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (ValueError, RuntimeError, RegistryError, OSError) as exc:
        print(f"apeloop {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
