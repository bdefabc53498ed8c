"""Benchmarks of the evaluation loop itself: ``apeloop bench-startup`` and ``apeloop bench-workers``.

Both time ``apeloop eval`` the way a user runs it: every run is a fresh ``apeloop eval`` process
(its own interpreter, imports, workers and first render) writing to a temporary directory, timed
from outside, while the benchmark watches its ``episodes.jsonl`` for the moment each record lands.

- ``bench-startup``: the wall time of a one-episode run (median over ``repeats`` fresh runs), and
  the median *warm* episode (``timing.episode_s`` of a longer run's records, the first record of
  each worker left out); their ratio is how many warm episodes the start-up costs.
- ``bench-workers``: one run per worker count (and backend) on the same seeds. *Start-up
  included*: the whole run's wall time. *Start-up excluded*: the time between the first and the
  last record, scaled to all episodes (the first ``W`` records of ``W`` workers land together,
  the other ``n - W`` follow at the pool's steady rate, so ``n (t_last - t_first) / (n - W)``).
  Speed-ups are against the first worker count; the records of every run are compared with the
  first run's by seed, timings left out (they must be identical: records are deterministic per seed).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from harness.eval.config import RunError
from harness.eval.records import scan_records
from harness.eval.rundir import EPISODES

POLL_S = 0.02
"""How often a timed run's ``episodes.jsonl`` is checked for new records, seconds."""


def timed_eval(eval_args: list[str], out: Path) -> dict[str, Any]:
    """Run ``apeloop eval EVAL_ARGS --out OUT --quiet`` in a fresh interpreter.

    Returns:
        ``wall_s`` (process start to exit), ``arrivals_s`` (when each record landed, seconds
        from the start) and ``records`` (their dicts, in file order).

    Raises:
        RunError: the run failed (its last error line named).
    """
    cmd = [sys.executable, "-m", "harness.cli", "eval", *eval_args, "--out", str(out), "--quiet"]
    path = out / EPISODES
    arrivals: list[float] = []
    seen = 0
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err)
        while True:
            done = proc.poll() is not None
            if path.exists():
                with path.open("rb") as fh:
                    fh.seek(seen)
                    new = fh.read()
                lines = new.count(b"\n")
                if lines:
                    now = time.perf_counter() - t0
                    arrivals += [now] * lines
                    seen += new.rfind(b"\n") + 1
            if done:
                break
            time.sleep(POLL_S)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            err.seek(0)
            said = [ln for ln in err.read().decode(errors="replace").splitlines() if ln.strip()]
            raise RunError(f"benchmark run {' '.join(eval_args)} failed: {said[-1] if said else proc.returncode}")
    records = [r.to_dict() for r in scan_records(path).records]
    return {"wall_s": wall, "arrivals_s": arrivals, "records": records}


def comparable(record: dict[str, Any]) -> dict[str, Any]:
    """A record without what differs between identical runs: its timings and the estimate's latency."""
    out = {k: v for k, v in record.items() if k != "timing"}
    estimate = out.get("estimate")
    if isinstance(estimate, dict) and isinstance(estimate.get("diagnostics"), dict):
        diagnostics = {k: v for k, v in estimate["diagnostics"].items() if k != "latency_s"}
        out["estimate"] = {**estimate, "diagnostics": diagnostics}
    return out


def same_records(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> bool:
    """Whether two runs hold the same records by seed, whatever order their workers finished in
    (:func:`comparable`: timings left out)."""

    def by_seed(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
        return sorted((comparable(x) for x in records), key=lambda x: int(x["seed"]))

    return by_seed(a) == by_seed(b)


def warm_episode_s(records: list[dict[str, Any]], workers: int) -> float:
    """Median ``timing.episode_s`` over the records but each worker's first (``workers`` of them)."""
    times = [r["timing"]["episode_s"] for r in records[max(workers, 1) :]]
    if not times:
        raise RunError("warm episodes: the run needs more episodes than workers")
    return float(statistics.median(times))


def startup(
    task: str, estimator: str, workers: int = 1, repeats: int = 3, warm_episodes: int = 20, root: Path | None = None
) -> dict[str, Any]:
    """Time to the first episode against a warm episode (see the module doc)."""
    if repeats < 1 or warm_episodes < workers + 1:
        raise RunError(f"need repeats >= 1 and warm episodes > workers, got {repeats} and {warm_episodes}")
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        base = ["--task", task, "--estimator", estimator, "--workers", str(workers)]
        ones = [timed_eval([*base, "--episodes", "1"], Path(tmp) / f"one-{i}") for i in range(repeats)]
        warm = timed_eval([*base, "--episodes", str(warm_episodes)], Path(tmp) / "warm")
    one_s = statistics.median(r["wall_s"] for r in ones)
    warm_s = warm_episode_s(warm["records"], workers)
    return {
        "task": task,
        "estimator": estimator,
        "workers": workers,
        "one_episode_runs_s": [r["wall_s"] for r in ones],
        "one_episode_run_s": one_s,
        "first_record_s": statistics.median(r["arrivals_s"][0] for r in ones),
        "warm_episode_s": warm_s,
        "warm_episodes": warm_episodes,
        "ratio": one_s / warm_s,
    }


def excluded_s(arrivals: list[float], workers: int) -> float:
    """A run's time without its start-up: ``n (t_last - t_first) / (n - W)`` (see the module doc)."""
    n = len(arrivals)
    if n <= workers:
        raise RunError(f"start-up excluded: needs more episodes than workers ({n} <= {workers})")
    return n * (arrivals[-1] - arrivals[0]) / (n - workers)


def workers_speedup(
    task: str,
    estimator: str,
    episodes: int = 100,
    counts: tuple[int, ...] = (1, 2),
    backends: tuple[str, ...] = ("mp",),
    root: Path | None = None,
) -> dict[str, Any]:
    """One run per backend and worker count on the same seeds (see the module doc)."""
    runs = []
    with tempfile.TemporaryDirectory(dir=root) as tmp:
        for backend in backends:
            for w in counts:
                args = ["--task", task, "--estimator", estimator, "--episodes", str(episodes), "--workers", str(w)]
                r = timed_eval([*args, "--backend", backend], Path(tmp) / f"{backend}-{w}")
                runs.append({"backend": backend, "workers": w, **r})
    first = runs[0]
    first_excluded = excluded_s(first["arrivals_s"], first["workers"])
    rows = []
    for r in runs:
        included, excluded = r["wall_s"], excluded_s(r["arrivals_s"], r["workers"])
        rows.append(
            {
                "backend": r["backend"],
                "workers": r["workers"],
                "included_s": included,
                "excluded_s": excluded,
                "speedup_included": first["wall_s"] / included,
                "speedup_excluded": first_excluded / excluded,
                "median_episode_s": statistics.median(x["timing"]["episode_s"] for x in r["records"]),
                "records_identical": same_records(r["records"], first["records"]),
            }
        )
    return {"task": task, "estimator": estimator, "episodes": episodes, "runs": rows}


def _cmd_startup(args: argparse.Namespace) -> int:
    from harness.eval.factory import category_tasks

    r = startup(args.task or category_tasks()[0], args.estimator, args.workers, args.repeats, args.warm_episodes)
    runs = ", ".join(f"{s:.2f}" for s in r["one_episode_runs_s"])
    print(
        f"{r['task']} {r['estimator']} ({r['workers']} worker(s)): one-episode run {r['one_episode_run_s']:.2f} s "
        f"(median of {runs}; first record after {r['first_record_s']:.2f} s); warm episode "
        f"{r['warm_episode_s']:.3f} s (median of {r['warm_episodes']}-episode run); ratio {r['ratio']:.1f}"
    )
    _write(args.json, r)
    return 0


def _write(path: str | None, result: dict[str, Any]) -> None:
    """``--json PATH``: the benchmark's numbers, as printed and more."""
    if path:
        Path(path).write_text(json.dumps(result, indent=2))


def _cmd_workers(args: argparse.Namespace) -> int:
    counts = tuple(int(w) for w in args.workers)
    from harness.eval.factory import category_tasks

    r = workers_speedup(args.task or category_tasks()[0], args.estimator, args.episodes, counts, tuple(args.backend))
    print(f"{r['task']} {r['estimator']}, {r['episodes']} episodes")
    print(
        f"{'backend':<8} {'workers':>7} {'wall s':>8} {'speed-up':>8} {'excl. s':>8} {'speed-up':>8} {'episode s':>9}  records"
    )
    for x in r["runs"]:
        print(
            f"{x['backend']:<8} {x['workers']:>7} {x['included_s']:>8.1f} {x['speedup_included']:>8.2f} "
            f"{x['excluded_s']:>8.1f} {x['speedup_excluded']:>8.2f} {x['median_episode_s']:>9.3f}  "
            f"{'identical' if x['records_identical'] else 'DIFFER'}"
        )
    _write(args.json, r)
    return 0 if all(x["records_identical"] for x in r["runs"]) else 1


def register(subparsers: Any) -> None:
    """Add ``bench-startup`` and ``bench-workers`` to an ``argparse`` subparsers action."""
    p = subparsers.add_parser(
        "bench-startup", help="wall time of a one-episode eval against a warm episode (fresh processes)"
    )
    p.add_argument("--task", default=None, help="default: the first registered category's task")
    p.add_argument("--estimator", default="oracle")
    p.add_argument("--workers", type=int, default=1, help="as eval's (default 1, eval's default)")
    p.add_argument("--repeats", type=int, default=3, help="one-episode runs (median)")
    p.add_argument("--warm-episodes", type=int, default=20, help="episodes of the run the warm episode comes from")
    p.add_argument("--json", default=None, help="also write the numbers to this file")
    p.set_defaults(func=_cmd_startup)
    p = subparsers.add_parser(
        "bench-workers", help="speed-up of eval with more workers, start-up included and excluded; records compared"
    )
    p.add_argument("--task", default=None, help="default: the first registered category's task")
    p.add_argument("--estimator", default="oracle")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", nargs="+", default=["1", "2"], help="worker counts (speed-ups against the first)")
    p.add_argument("--backend", nargs="+", default=["mp"], help="mp and/or ray (ray needs apeloop[ray])")
    p.add_argument("--json", default=None, help="also write the numbers to this file; exit 1 if records differ")
    p.set_defaults(func=_cmd_workers)
