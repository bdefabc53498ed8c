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

A run with a shard (``EvalConfig.shard``, ``--shard I/N``) runs and records only its shard's
seeds (:func:`~harness.eval.config.run_seeds`) and resumes only as the same shard;
:mod:`harness.eval.merge` joins the shards into one run's directory.

JSON files are written to a temporary file, fsynced and renamed, so a kill leaves the old or
the new file, never half of one. An exclusive lock on ``OUT/.lock`` refuses a second run into
the same directory while one is running.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import platform
import subprocess
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from harness.contract.errors import ApeloopError
from harness.contract.estimator import Estimator
from harness.contract.registry import POLICIES, parse_spec
from harness.eval.assets import ASSET_FILE, check_asset_unchanged
from harness.eval.config import RESUMABLE_FIELDS, EvalConfig, RunError, run_seeds
from harness.eval.factory import (
    check_task_inputs,
    estimator_config,
    estimator_provenance,
    make_policy,
    make_task_env,
    open_estimator,
    task_class,
)
from harness.eval.records import (
    HARNESS_FAILURES,
    SCHEMA_VERSION,
    EpisodeRecord,
    RecordLog,
    RunSummary,
    read_json,
    scan_records,
)
from harness.eval.summary import summarize_run

ATTEMPTS = "attempts.jsonl"
"""Earlier attempts of episodes run again with ``--retry`` (seed, failure, error, timing)."""

BACKENDS = ("mp", "ray")
"""Where workers run episodes: processes on this machine (``mp``) or Ray actors
(:mod:`harness.eval.ray_workers`). The backend is no part of a run's configuration: the
records are the same, so a run resumes under either."""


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


def _check_config(out: Path, config: EvalConfig, moved: bool = False) -> None:
    """Refuse to resume a directory that holds another run (the episode count and the fault
    limits may change: :data:`~harness.eval.config.RESUMABLE_FIELDS`; the shard may not; with
    ``moved``, its objects were found unchanged under another ``--asset`` path)."""
    path = out / "config.json"
    if path.exists():
        old = read_json(path)
        try:
            kept = {k: getattr(config, k) for k in RESUMABLE_FIELDS}
            if moved and isinstance(old, dict) and old.get("asset"):
                kept["asset"] = config.asset
            stored = EvalConfig.from_dict({**old, **kept}) if isinstance(old, dict) else None
        except ApeloopError:
            stored = None
        if stored is not None and stored != config and dataclasses.replace(stored, shard=config.shard) == config:
            was, now = (f"shard {c.shard}" if c.shard else "no shard" for c in (stored, config))
            raise RunError(f"{out} holds this run as {was}, not {now}; a shard resumes only as the same shard")
        if stored != config:
            wanted = config.to_dict()
            held: dict[str, Any] = stored.to_dict() if stored is not None else old if isinstance(old, dict) else {}
            keys = sorted(k for k in set(held) | set(wanted) if held.get(k) != wanted.get(k))
            what = ", ".join(f"{k} {held.get(k)!r} -> {wanted.get(k)!r}" for k in keys) or f"its config.json: {old}"
            raise RunError(
                f"{out} holds results of another run (changed: {what}); use a new --out or the same settings"
            )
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
        "estimator": estimator_provenance(estimator),
        "seeds": run_seeds(config),
        "git_revision": rev,
        "versions": versions,
        "python": platform.python_version(),
        "schema_version": SCHEMA_VERSION,
    }


def _records(
    config: EvalConfig,
    seeds: list[int],
    workers: int,
    estimator: Estimator,
    rerun_dir: Path | None,
    backend: str = "mp",
) -> Iterable[EpisodeRecord]:
    if backend == "ray":
        from harness.eval.ray_workers import run_ray

        yield from run_ray(config, seeds, workers, config.episode_timeout, rerun_dir=rerun_dir)
        return
    if workers <= 0:  # in this process (the estimator in its own, as always), no watchdog
        from harness.eval.episode import run_episode

        env = make_task_env(config)
        policy = make_policy(config.policy)
        try:
            for seed in seeds:
                yield run_episode(env, estimator, policy, seed, config, rerun_dir)
        finally:
            env.close()
        return
    from harness.eval.workers import run_parallel

    yield from run_parallel(config, seeds, workers, config.episode_timeout, rerun_dir=rerun_dir)


def _session(
    backend: str, address: str | None, workers: int, note: Callable[[str], None]
) -> contextlib.AbstractContextManager[int]:
    """What the backend holds for the run (Ray: the connection to its cluster; mp: nothing);
    gives the workers to run."""
    if backend != "ray":
        return contextlib.nullcontext(workers)
    from harness.eval.ray_workers import ray_session

    return ray_session(address, workers, note)


def _append_line(fh: Any, data: dict[str, Any]) -> None:
    """Append one JSON line to an unbuffered file and fsync it (a failed write leaves at most a
    torn last line, which the next resume cuts off)."""
    view = memoryview((json.dumps(data) + "\n").encode())
    while view:
        view = view[fh.write(view) :]
    os.fsync(fh.fileno())


def _retry(out: Path, log: RecordLog, seeds: set[int]) -> None:
    """Take the records of ``seeds`` out of ``episodes.jsonl`` to run them again: first append
    them to ``attempts.jsonl`` (fsynced), then write the file without them and rename it over
    the old one, so a kill at any moment loses neither a record nor an earlier attempt."""
    with (out / ATTEMPTS).open("ab", buffering=0) as fh:
        for r in log.records:
            if r.seed in seeds:
                _append_line(fh, {"seed": r.seed, "failure": r.failure, "error": r.error, "timing": dict(r.timing)})
    path = out / "episodes.jsonl"
    tmp = path.with_name(".episodes.jsonl.tmp")
    with tmp.open("wb") as fh:
        for r in log.records:
            if r.seed not in seeds:
                fh.write((json.dumps(r.to_dict()) + "\n").encode())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _previous_attempts(out: Path) -> dict[int, list[dict[str, Any]]]:
    """Earlier attempts of retried episodes, by seed (a torn last line is ignored)."""
    path, attempts = out / ATTEMPTS, dict[int, list[dict[str, Any]]]()
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                a = json.loads(line)
            except json.JSONDecodeError:
                continue
            attempts.setdefault(int(a["seed"]), []).append(a)
    return attempts


def _check_backend(backend: str, address: str | None, workers: int) -> None:
    """Refuse a backend that cannot run, before anything is written (Ray missing included)."""
    if backend not in BACKENDS:
        raise RunError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if address is not None and backend != "ray":
        raise RunError(f"--address {address} names a Ray cluster; it needs --backend ray")
    if backend == "ray":
        if workers < 1:
            raise RunError(f"--backend ray runs episodes in Ray actors: --workers must be >= 1, got {workers}")
        from harness.eval.ray_workers import import_ray

        import_ray()


def run_eval(
    config: EvalConfig,
    out: Path,
    on_episode: Callable[[EpisodeRecord, int, int], None] | None = None,
    workers: int = 0,
    rerun: bool = False,
    on_note: Callable[[str], None] | None = None,
    retry: Iterable[str] = (),
    backend: str = "mp",
    address: str | None = None,
) -> RunSummary:
    """Run (or resume) an evaluation into ``out``; returns the summary.

    Before anything is written, the estimator is built in its own process and prepared for
    the task's category (a missing or broken checkpoint fails here), and the policy and a user
    asset are checked.

    Args:
        config: What to evaluate.
        out: Output directory (created; resumed if it holds the same run).
        on_episode: Called after each episode with (record, episodes done, episodes wanted).
        workers: Worker processes, each watched per episode (0: run in this process); at most
            one per CPU.
        rerun: Also write one rerun recording per episode to ``out/rerun/<seed>.rrd``.
        on_note: Called with one line for anything worth knowing that is no error (what the
            resume dropped, a capped worker count).
        retry: Failure classes whose recorded episodes run again (``worker_timeout``...); the
            earlier attempts are kept in ``OUT/attempts.jsonl`` and in the new record.
        backend: Where the workers run (:data:`BACKENDS`): ``mp``, processes on this machine;
            ``ray``, Ray actors (``workers`` >= 1 of them), on a local cluster or at ``address``.
        address: The Ray cluster to join (``HEAD:6379``; None: a local one of ``workers`` CPUs).
    """
    note = on_note or (lambda line: None)
    if workers < 0:
        raise RunError(f"workers must be >= 0 (0: in this process), got {workers}")
    _check_backend(backend, address, workers)
    if backend == "mp" and workers > 0:  # its imports overlap the checks below
        from harness.eval.workers import worker_context

        worker_context()
    if address is None and workers > (cpus := os.cpu_count() or 1):
        note(f"--workers {workers} is more than this machine's {cpus} CPUs; running {cpus}")
        workers = cpus
    retry = tuple(retry)
    unknown = sorted(
        set(retry) - set(HARNESS_FAILURES) - set(POLICIES.get(parse_spec(config.policy)[0]).failure_classes)
    )
    if unknown:
        raise RunError(f"--retry {unknown}: not failure classes of this run; choose from {HARNESS_FAILURES}")
    make_policy(config.policy)
    check_task_inputs(config)  # a broken asset fails here, before anything is written
    estimator = open_estimator(
        config.estimator, timeout=config.estimator_timeout, python=config.estimator_python, threads=None
    )
    try:
        estimator.prepare(task_class(config.task).category.name)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunError(f"cannot write to output directory {out}: {exc}") from exc
        with _locked(out), _session(backend, address, workers, note) as workers:
            summary = _run_locked(config, out, estimator, workers, rerun, note, on_episode, retry, backend)
    finally:
        estimator.close()
    return summary


def _run_locked(
    config: EvalConfig,
    out: Path,
    estimator: Estimator,
    workers: int,
    rerun: bool,
    note: Callable[[str], None],
    on_episode: Callable[[EpisodeRecord, int, int], None] | None,
    retry: tuple[str, ...],
    backend: str,
) -> RunSummary:
    episodes_path = out / "episodes.jsonl"
    log = scan_records(episodes_path)
    for line in log.notes(episodes_path):
        note(line)
    fingerprint = check_asset_unchanged(out, config, bool(log.records))  # the same objects, wherever they lie
    _check_config(out, config, moved=fingerprint is not None and (out / ASSET_FILE).exists())
    _check_estimator(out, estimator, bool(log.records))
    if fingerprint is not None:
        write_json_atomic(out / ASSET_FILE, fingerprint)
    wanted = run_seeds(config)  # the whole run's seeds, or its shard's
    again = {r.seed for r in log.records if r.failure in retry} & set(wanted)
    if again:
        note(f"running {len(again)} episodes again ({', '.join(retry)}); earlier attempts kept in {out / ATTEMPTS}")
        _retry(out, log, again)
        log = scan_records(episodes_path)
    records = list(log.records)
    previous = _previous_attempts(out)
    done = {r.seed for r in records}
    todo = [s for s in wanted if s not in done]
    if workers > 0:  # the workers run their own estimators: free this one's process (and weights)
        estimator.close()  # its resolved options and provenance stay readable for the summary

    def cannot_write(exc: OSError) -> RunError:  # a full disk: the records written so far stay
        return RunError(f"cannot write {episodes_path}: {exc.strerror or exc}; rerun to resume")

    with episodes_path.open("ab", buffering=0) as fh:
        fh.truncate(log.valid_bytes)  # cut a torn tail; the valid records stay untouched
        for record in _records(config, todo, workers, estimator, out / "rerun" if rerun else None, backend):
            if record.seed in previous:
                record = dataclasses.replace(record, previous_attempts=previous[record.seed])
            try:
                _append_line(fh, record.to_dict())
            except OSError as exc:
                raise cannot_write(exc) from exc
            records.append(record)
            if on_episode is not None:
                on_episode(record, len(records), len(wanted))
    by_seed = {r.seed: r for r in records}
    ordered = [by_seed[s] for s in wanted if s in by_seed]
    summary = summarize_run(ordered, config, provenance(config, estimator))
    write_json_atomic(out / "summary.json", summary.to_dict())
    return summary
