"""A run directory, the one owner of its files: their names, the lock, atomic writes, the records,
the earlier attempts, the summary and the schema check. ``apeloop eval`` (:mod:`harness.eval.runner`)
writes one, ``merge`` (:mod:`harness.eval.merge`) joins several into one, and ``report``,
``compare``, ``check`` and the trackers read them, all through :class:`RunDir`.

Files:

- ``config.json``: the resolved run configuration (a rerun must match it to resume).
- ``estimator.json``: the estimator's resolved options (model weights' hashes included).
- ``asset.json``: the fingerprint of a run's user objects (:mod:`harness.eval.assets`).
- ``episodes.jsonl``: one JSON record per episode, appended, flushed and fsynced as each
  finishes; a torn last line left by a kill is cut off, never rewritten.
- ``attempts.jsonl``: earlier attempts of episodes run again with ``--retry``.
- ``summary.json``: the aggregates, rewritten at the end of a run.
- ``rerun/<seed>.rrd``: rerun recordings (``--rerun``).
- ``.lock``: held exclusively by the run writing the directory, shared by a merge reading it.

JSON files are written to a temporary file, fsynced and renamed, so a kill leaves the old or the
new file, never half of one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import json
import os
import platform
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

from harness.eval.config import RunError
from harness.eval.jsonfiles import ResultsError, read_json
from harness.eval.records import EpisodeRecord, RecordLog, Run, RunSummary, scan_records

CONFIG = "config.json"
ESTIMATOR = "estimator.json"
ASSET = "asset.json"
EPISODES = "episodes.jsonl"
ATTEMPTS = "attempts.jsonl"
SUMMARY = "summary.json"
RERUN = "rerun"
LOCK = ".lock"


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


def write_jsonl_atomic(path: Path, rows: Iterable[Mapping[str, Any]]) -> None:
    """One JSON line per row, as a run appends them, through a fsynced temporary file."""
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("wb") as fh:
        for row in rows:
            fh.write((json.dumps(row) + "\n").encode())
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def append_line(fh: BinaryIO, data: Mapping[str, Any]) -> None:
    """Append one JSON line to an unbuffered file and fsync it (a failed write leaves at most a
    torn last line, which the next resume cuts off)."""
    view = memoryview((json.dumps(data) + "\n").encode())
    while view:
        view = view[fh.write(view) or 0 :]
    os.fsync(fh.fileno())


def fsync_dir(path: Path) -> None:
    """Make a rename inside ``path`` durable."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclasses.dataclass(frozen=True)
class RunDir:
    """The files of one run directory (see the module's docstring)."""

    path: Path

    def file(self, name: str) -> Path:
        return self.path / name

    @property
    def rerun(self) -> Path:
        return self.path / RERUN

    # --- locks ---------------------------------------------------------------------------------

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[None]:
        """Hold the directory for a run writing it; a second run is refused at once, naming
        the holder."""
        try:
            fh = self.file(LOCK).open("a+")
        except OSError as exc:
            raise RunError(f"cannot write to output directory {self.path}: {exc}") from exc
        try:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                raise RunError(f"{self.path} is in use by {holder}; wait for it or choose another --out") from None
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()} on {platform.node()}\n")
            fh.flush()
            yield
        finally:
            fh.close()

    @contextlib.contextmanager
    def shared(self, error: Callable[[str], Exception], advice: str) -> Iterator[None]:
        """Hold the directory for reading it whole: a run still writing it is refused (``error``
        of a message naming its holder, then ``advice``), and no run starts in it until this is
        released."""
        lock = self.file(LOCK)
        if not lock.exists():
            yield
            return
        with lock.open("r") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = fh.read().strip() or "another process"
                raise error(f"{self.path} is in use by {holder}; {advice}") from None
            yield

    # --- reading -------------------------------------------------------------------------------

    def read_config(self) -> Any:
        """``config.json`` as stored (None without one)."""
        path = self.file(CONFIG)
        return read_json(path) if path.exists() else None

    def records(self) -> RecordLog:
        """The records of ``episodes.jsonl`` (:func:`~harness.eval.records.scan_records`)."""
        return scan_records(self.file(EPISODES))

    def record_notes(self, log: RecordLog) -> list[str]:
        """What reading the records dropped, one line each, naming the file."""
        return log.notes(self.file(EPISODES))

    def summary(self) -> RunSummary | None:
        """``summary.json`` (None without one), its schema checked."""
        path = self.file(SUMMARY)
        return RunSummary.from_dict(read_json(path), str(path)) if path.exists() else None

    def estimator_options(self) -> Any:
        """The options the recorded episodes were run with: ``estimator.json``, or for a run
        written before it, its summary's; None when neither says."""
        if self.file(ESTIMATOR).exists():
            return read_json(self.file(ESTIMATOR))
        summary = self.summary()
        return None if summary is None else summary.provenance.get("estimator_options")

    def fingerprint(self) -> dict[str, Any] | None:
        """``asset.json`` (None where there is none)."""
        path = self.file(ASSET)
        if not path.exists():
            return None
        d = read_json(path)
        return d if isinstance(d, dict) else None

    def attempts(self) -> list[dict[str, Any]]:
        """Earlier attempts in ``attempts.jsonl``, in file order; a torn last line is skipped."""
        out: list[dict[str, Any]] = []
        path = self.file(ATTEMPTS)
        if path.exists():
            for line in path.read_text().splitlines():
                with contextlib.suppress(json.JSONDecodeError):
                    attempt = json.loads(line)
                    if isinstance(attempt, dict) and isinstance(attempt.get("seed"), int):
                        out.append(attempt)
        return out

    def attempts_by_seed(self) -> dict[int, list[dict[str, Any]]]:
        by_seed: dict[int, list[dict[str, Any]]] = {}
        for a in self.attempts():
            by_seed.setdefault(a["seed"], []).append(a)
        return by_seed

    def load(self) -> Run:
        """The run as ``report``, ``compare`` and ``check`` read it: its summary and the records
        of its own seeds."""
        summary_path, episodes_path = self.file(SUMMARY), self.file(EPISODES)
        if not summary_path.is_file() or not episodes_path.is_file():
            raise ResultsError(f"{self.path}: not an apeloop eval results directory (needs {SUMMARY} and {EPISODES})")
        summary = self.summary()
        assert summary is not None
        log = self.records()
        seeds = set(summary.provenance.get("seeds", []))
        records = [r for r in log.records if not seeds or r.seed in seeds]
        return Run(self.path, summary, records, tuple(self.record_notes(log)))

    # --- writing -------------------------------------------------------------------------------

    def write(self, name: str, data: Any) -> None:
        """One of the JSON files, atomically."""
        write_json_atomic(self.file(name), data)

    def write_records(self, records: Sequence[EpisodeRecord]) -> None:
        """``episodes.jsonl`` holding exactly ``records``, atomically."""
        write_jsonl_atomic(self.file(EPISODES), (r.to_dict() for r in records))

    def write_attempts(self, attempts: Sequence[Mapping[str, Any]]) -> None:
        write_jsonl_atomic(self.file(ATTEMPTS), attempts)

    @contextlib.contextmanager
    def appending(self, log: RecordLog) -> Iterator[Callable[[EpisodeRecord], None]]:
        """Append records one by one after the valid ones of ``log`` (a torn tail is cut first);
        each is on disk when the call returns. A write that fails (a full disk) is a
        :class:`RunError`; the records written so far stay."""
        path = self.file(EPISODES)
        with path.open("ab", buffering=0) as fh:
            fh.truncate(log.valid_bytes)

            def append(record: EpisodeRecord) -> None:
                try:
                    append_line(fh, record.to_dict())
                except OSError as exc:
                    raise RunError(f"cannot write {path}: {exc.strerror or exc}; rerun to resume") from exc

            yield append

    def retry(self, log: RecordLog, seeds: set[int]) -> None:
        """Take the records of ``seeds`` out of ``episodes.jsonl`` to run them again: first append
        them to ``attempts.jsonl`` (fsynced), then write the file without them and rename it over
        the old one, so a kill at any moment loses neither a record nor an earlier attempt."""
        with self.file(ATTEMPTS).open("ab", buffering=0) as fh:
            for r in log.records:
                if r.seed in seeds:
                    append_line(fh, {"seed": r.seed, "failure": r.failure, "error": r.error, "timing": dict(r.timing)})
        self.write_records([r for r in log.records if r.seed not in seeds])


def load_run(path: str | Path) -> Run:
    """Load ``summary.json`` and ``episodes.jsonl`` of a results directory (the run's seeds only)."""
    return RunDir(Path(path)).load()
