"""Experiment tracking for ``apeloop eval --report-to wandb,tensorboard``: the run mirrored live.

The run's directory stays the source of truth; a tracker only mirrors it
(:mod:`harness.eval.tracking_backends` says what each backend logs). It is fed by the driver,
the one process that appends to ``episodes.jsonl``, so it reports the same whatever the worker
count; each record is logged as it is recorded.

A tracker never fails a run. A backend starts (imports its library, opens its run) at the
first episode recorded, when ``config.json`` and ``estimator.json`` exist, or at the end if the
invocation ran none; any exception it raises then or later (a missing package, no network, a
full disk) is caught and reported once as a warning, and that backend is dropped for the rest
of the run. The records and the summary are the same as without it.

Resume: an invocation logs the episodes it runs, not those recorded before it (a note says how
many it left out), and the whole run's summary. TensorBoard's directory gathers every
invocation's episodes into one run; wandb gets one run per invocation.
"""

from __future__ import annotations

import contextlib
import difflib
import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from harness.eval.config import EvalConfig, RunError, episode_index
from harness.eval.records import EpisodeRecord
from harness.eval.tracking_backends import BACKENDS, Backend, RunFiles, episode_row, read_summary

T = TypeVar("T")

INSTALL_HINT = "install it with: pip install 'apeloop[tracking]'"


def parse_report_to(values: Sequence[str] | None) -> tuple[str, ...]:
    """The backends ``--report-to`` names (repeated, comma-separated, or both), once each, in order.

    Raises:
        RunError: a name that is no backend, or a flag that names none.
    """
    if not values:
        return ()
    names = [n.strip() for v in values for n in v.split(",") if n.strip()]
    for name in names:
        if name not in BACKENDS:
            close = difflib.get_close_matches(name, list(BACKENDS), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else "."
            raise RunError(
                f"--report-to {name!r}: no such tracker{hint} Choose from {', '.join(BACKENDS)}"
                " (comma-separated or the flag repeated)"
            )
    if not names:
        raise RunError(f"--report-to names no tracker; choose from {', '.join(BACKENDS)}")
    return tuple(dict.fromkeys(names))


def failure_line(name: str, exc: BaseException) -> str:
    """The warning for a backend that raised: what happened, and that the run goes on."""
    message = " ".join(str(exc).split()).rstrip(".") or "no message"
    hint = f"; {INSTALL_HINT}" if isinstance(exc, ImportError) else ""
    return (
        f"--report-to {name}: {type(exc).__name__}: {message}{hint}; not reporting to {name} for the rest"
        " of this run (the run goes on, its files are unchanged)"
    )


class RunTracker:
    """Mirrors one ``apeloop eval`` invocation to the named backends, never failing it.

    Use it as a context manager around the run: :meth:`episode` for each record as it is
    recorded, :meth:`finish` once the run has written ``summary.json``; leaving the block
    without :meth:`finish` (the run raised) closes the backends as a run that stopped. With no
    backend named every method does nothing.
    """

    def __init__(
        self,
        names: Sequence[str],
        out: Path,
        config: EvalConfig,
        project: str | None = None,
        warn: Callable[[str], None] | None = None,
        note: Callable[[str], None] | None = None,
    ) -> None:
        """
        Args:
            names: Backends to report to (:func:`parse_report_to`).
            out: The run's directory.
            config: The run's configuration (its seed gives each episode's index).
            project: The wandb project (None: ``WANDB_PROJECT``, else ``apeloop``).
            warn: Called with one line when a backend fails (once per backend).
            note: Called with one line on what the tracker leaves out (a resume's earlier episodes).
        """
        self._names = tuple(names)
        self._out = out
        self._seed = config.seed
        self._project = project
        self._warn = warn or (lambda line: None)
        self._note = note or (lambda line: None)
        self._backends: dict[str, Backend] | None = None  # None: not started yet
        self._logged = 0

    def __enter__(self) -> RunTracker:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self._close(None)

    def _guard(self, name: str, action: Callable[[], T], drop: bool = True) -> T | None:
        """``action()``; if it raises, warn once and (``drop``) close and drop backend ``name``."""
        try:
            return action()
        except Exception as exc:  # a tracker never fails the run, whatever it raises
            self._warn(failure_line(name, exc))
            backend = (self._backends or {}).pop(name, None)
            if drop and backend is not None:
                with contextlib.suppress(Exception):
                    backend.finish(None)
            return None

    def _start(self, name: str) -> Backend:
        return BACKENDS[name](RunFiles.read(self._out, self._project))

    def _started(self) -> dict[str, Backend]:
        """The running backends, starting them on the first call."""
        if self._backends is None:
            self._backends = {}
            for name in self._names:
                backend = self._guard(name, functools.partial(self._start, name))
                if backend is not None:
                    self._backends[name] = backend
        return self._backends

    @staticmethod
    def _log(backend: Backend, record: EpisodeRecord, index: int) -> None:
        backend.episode(index, episode_row(record, index))

    def episode(self, record: EpisodeRecord) -> None:
        """Log one record, as it was appended to ``episodes.jsonl``."""
        if not self._names:
            return
        index = episode_index(self._seed, record.seed)
        for name, backend in list(self._started().items()):
            self._guard(name, functools.partial(self._log, backend, record, index))
        self._logged += 1

    def finish(self) -> None:
        """Log the run's ``summary.json``, close every backend, and say what a resume left out."""
        if not self._names:
            return
        backends = self._started()
        if not backends:  # none started, or every one failed: nothing to report, nothing to say
            return
        summary = self._guard(", ".join(backends), functools.partial(read_summary, self._out), drop=False)
        self._close(summary)
        total = None if summary is None else summary.get("episodes")
        if isinstance(total, int) and total > self._logged:
            self._note(
                f"--report-to: logged the {self._logged} episodes this invocation ran; the {total - self._logged}"
                f" recorded before it are in {self._out / 'episodes.jsonl'}, not logged again (the summary covers"
                f" all {total})"
            )

    def _close(self, summary: dict[str, Any] | None) -> None:
        """Close the backends still running with ``summary`` (None: the run stopped before it)."""
        backends, self._backends = self._backends or {}, {}
        for name, backend in backends.items():
            self._guard(name, functools.partial(backend.finish, summary), drop=False)
