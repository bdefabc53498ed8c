"""Runs behind ``apeloop eval``: a directory of episode records that resumes where it stopped.

Files in the output directory:

- ``config.json``: the resolved run configuration (a rerun must match it to resume).
- ``estimator.json``: the estimator's resolved options (model weights' hashes included); a rerun
  whose estimator resolves differently (say, a retrained checkpoint) refuses to resume.
- ``episodes.jsonl``: one JSON record per episode (:class:`~harness.eval.records.EpisodeRecord`),
  appended, flushed and fsynced as each finishes. A rerun into the same directory skips the
  seeds already recorded; a torn last line left by a kill is cut off, never rewritten.
- ``summary.json``: aggregates (:func:`~harness.eval.summary.summarize_run`), rewritten at the
  end of a run.

JSON files are written to a temporary file, fsynced and renamed, so a kill leaves the old or
the new file, never half of one. An exclusive lock on ``OUT/.lock`` refuses a second run into
the same directory while one is running.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import platform
import subprocess
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from harness.contract.estimator import Estimator
from harness.eval.config import EvalConfig, RunError, episode_seeds
from harness.eval.factory import check_task_inputs, estimator_config, make_estimator, make_policy, make_task_env
from harness.eval.records import SCHEMA_VERSION, EpisodeRecord, RunSummary, read_json, scan_records
from harness.eval.summary import summarize_run


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` through a fsynced temporary file and a rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with tmp.open("w") as fh:
            fh.write(json.dumps(data, indent=2) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise RunError(f"cannot write {path}: {exc}") from exc


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``out`` for the run; a second run is refused at once."""
    try:
        fh = (out / ".lock").open("a+")
    except OSError as exc:
        raise RunError(f"cannot write to output directory {out}: {exc}") from exc
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            raise RunError(f"{out} is in use by {holder}; wait for it or choose another --out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"pid {os.getpid()} on {platform.node()}\n")
        fh.flush()
        yield
    finally:
        fh.close()


def _check_estimator(out: Path, estimator: Estimator, has_records: bool) -> None:
    """Refuse to add episodes of another estimator (same spec, other weights) to a run."""
    options = json.loads(json.dumps(estimator_config(estimator)))
    path, summary = out / "estimator.json", out / "summary.json"
    old = None  # the options the recorded episodes were run with
    if has_records:
        if path.exists():
            old = read_json(path)
        elif summary.exists():  # runs written before estimator.json
            old = read_json(summary).get("provenance", {}).get("estimator_options")
    if old is not None and old != options:
        changed = sorted(k for k in set(old) | set(options) if old.get(k) != options.get(k))
        raise RunError(
            f"{out} holds episodes of another estimator (changed: "
            + ", ".join(f"{k} {old.get(k)!r} -> {options.get(k)!r}" for k in changed)
            + "); use a new --out or delete it"
        )
    write_json_atomic(path, options)


def _check_config(out: Path, config: EvalConfig) -> None:
    """Refuse to resume a directory that holds another run (the episode count may grow)."""
    path = out / "config.json"
    if path.exists():
        old = read_json(path)
        try:
            same = EvalConfig.from_dict({**old, "episodes": config.episodes}) == config
        except Exception:
            same = False
        if not same:
            raise RunError(f"{out} holds results of another run ({old}); use a new --out or the same settings")
    write_json_atomic(path, config.to_dict())


def provenance(config: EvalConfig, estimator: Estimator) -> dict[str, Any]:
    """Resolved configuration, seeds, git revision and package versions of a run."""
    from importlib import metadata

    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, cwd=Path(__file__).parent
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        rev = "unknown"
    versions: dict[str, str | None] = {}
    for pkg in ("apeloop", "mani-skill", "sapien", "torch", "numpy", "mink", "mujoco", "gymnasium"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "config": config.to_dict(),
        "estimator_options": estimator_config(estimator),
        "seeds": episode_seeds(config.seed, config.episodes),
        "git_revision": rev,
        "versions": versions,
        "python": platform.python_version(),
        "schema_version": SCHEMA_VERSION,
    }


def _records(
    config: EvalConfig, seeds: list[int], workers: int, episode_timeout: float, rerun_dir: Path | None
) -> Iterable[EpisodeRecord]:
    if workers <= 0:  # in this process, no watchdog (tests, debugging)
        from harness.eval.episode import run_episode

        env = make_task_env(config)
        estimator, policy = make_estimator(config.estimator), make_policy(config.policy)
        try:
            for seed in seeds:
                yield run_episode(env, estimator, policy, seed, config, rerun_dir)
        finally:
            env.close()
        return
    from harness.eval.workers import run_parallel

    yield from run_parallel(config, seeds, workers, episode_timeout, rerun_dir=rerun_dir)


def run_eval(
    config: EvalConfig,
    out: Path,
    on_episode: Callable[[EpisodeRecord, int, int], None] | None = None,
    workers: int = 0,
    episode_timeout: float = 120.0,
    rerun: bool = False,
    on_note: Callable[[str], None] | None = None,
) -> RunSummary:
    """Run (or resume) an evaluation into ``out``; returns the summary.

    Args:
        config: What to evaluate.
        out: Output directory (created; resumed if it holds the same run).
        on_episode: Called after each episode with (record, episodes done, episodes wanted).
        workers: Worker processes, each watched per episode (0: run in this process).
        episode_timeout: Watchdog limit per episode, seconds (workers > 0).
        rerun: Also write one rerun recording per episode to ``out/rerun/<seed>.rrd``.
        on_note: Called with one line for anything the resume dropped (a torn line, duplicates).
    """
    if workers < 0:
        raise RunError(f"workers must be >= 0 (0: in this process), got {workers}")
    estimator = make_estimator(config.estimator)
    make_policy(config.policy)
    check_task_inputs(config)  # a broken asset fails here, before anything is written
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f"cannot write to output directory {out}: {exc}") from exc
    with _locked(out):
        episodes_path = out / "episodes.jsonl"
        log = scan_records(episodes_path)
        for note in log.notes(episodes_path):
            if on_note is not None:
                on_note(note)
        records = list(log.records)
        _check_config(out, config)
        _check_estimator(out, estimator, bool(records))
        wanted = episode_seeds(config.seed, config.episodes)
        done = {r.seed for r in records}
        todo = [s for s in wanted if s not in done]
        with episodes_path.open("ab") as fh:
            fh.truncate(log.valid_bytes)  # cut a torn tail; the valid records stay untouched
            for record in _records(config, todo, workers, episode_timeout, out / "rerun" if rerun else None):
                fh.write((json.dumps(record.to_dict()) + "\n").encode())
                fh.flush()
                os.fsync(fh.fileno())
                records.append(record)
                if on_episode is not None:
                    on_episode(record, len(records), len(wanted))
        by_seed = {r.seed: r for r in records}
        ordered = [by_seed[s] for s in wanted if s in by_seed]
        summary = summarize_run(ordered, config, provenance(config, estimator))
        write_json_atomic(out / "summary.json", summary.to_dict())
    return summary
