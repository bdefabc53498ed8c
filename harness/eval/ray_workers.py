"""Episodes on a Ray cluster: long-lived actors, the driver's watchdog, exactly-once records.

``apeloop eval --backend ray`` runs episodes in Ray actors instead of worker processes. Each
actor builds its :class:`~harness.eval.workers.EpisodeKit` once, with the multiprocessing
worker's own :func:`~harness.eval.workers.open_kit` (task, estimator, policy, warm-up), then runs
the seeds the driver sends it, one call per episode. The driver watches every episode as
:func:`~harness.eval.workers.run_parallel` does and records the same faults:

- an actor whose episode exceeds ``episode_timeout`` (counted from the call) is killed
  (``ray.kill``) and replaced; the episode is recorded as ``worker_timeout``;
- an actor that dies (its process exits or is killed, its node is lost: ``RayActorError``), or
  whose episode raises, is replaced; the episode is recorded as ``worker_crashed``.

Records are exactly once. Ray runs nothing again on its own: actors have ``max_restarts=0`` (the
driver replaces them itself) and their calls ``max_task_retries=0``. Each seed goes to one call
of one actor, and the driver takes one outcome of that call, its record or the failure recorded
in its place, and forgets the call before it yields. The driver is the only writer of the run
directory: the runner appends and fsyncs each record before it takes the next, and recordings
(``--rerun``) come back as bytes, so they land in the run's directory whichever node ran them.
Ray ends the actors of a driver that dies; the episodes it had not recorded run on resume, with
either backend.

Ray is imported only here, and this module only when the Ray backend is asked for.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import tempfile
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from harness.eval.config import EvalConfig, RunError
from harness.eval.records import EpisodeRecord
from harness.eval.scheduling import Event, Slot, schedule
from harness.eval.workers import EpisodeKit, open_kit

INSTALL_HINT = "pip install 'apeloop[ray]'"
"""How to get the backend's one dependency."""

KitFactory = Callable[[EvalConfig], EpisodeKit]
"""Builds an actor's kit from the run's configuration (:func:`~harness.eval.workers.open_kit`;
tests pass stand-ins). It is pickled to the actors, so it must be importable there."""


def import_ray() -> Any:
    """The ``ray`` module; :class:`RunError` naming the extra to install when it is missing."""
    try:
        import ray
    except ImportError:
        raise RunError(f"--backend ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def _one_line(exc: BaseException, limit: int = 400) -> str:
    """An exception's message on one line, without Ray's list of common causes."""
    text = " ".join(str(exc).split()).partition(" Some common causes")[0]
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Refuse at once a ``HOST:PORT`` where nothing listens (Ray itself retries for minutes);
    other forms (``auto``, ``ray://...``) are left to Ray."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or "://" in address or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise RunError(
            f"cannot join the Ray cluster at {address}: {exc.strerror or exc} (is `ray start --head` running there?)"
        ) from None


@contextlib.contextmanager
def ray_session(address: str | None, workers: int, note: Callable[[str], None]) -> Iterator[int]:
    """Connect to Ray for one run; yields how many actors to run.

    Without ``address`` a local cluster of ``workers`` CPUs is started; with one (``HEAD:6379``)
    the cluster there is joined and ``workers`` is capped to its CPUs (an actor takes one). A
    process that is already connected (its caller ran ``ray.init``) keeps its connection. Only a
    connection made here is closed at the end.

    Args:
        address: The cluster's address, or None for a local cluster.
        workers: Actors wanted.
        note: Told when the cluster has fewer CPUs than ``workers``.
    """
    ray = import_ray()
    ours = not ray.is_initialized()
    if ours:
        try:
            if address is None:
                ray.init(address="local", num_cpus=workers, logging_level=logging.WARNING)
            else:
                _check_reachable(address)
                ray.init(address=address, logging_level=logging.WARNING)
        except RunError:
            raise
        except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError...
            where = f"join the Ray cluster at {address}" if address else "start a local Ray cluster"
            raise RunError(f"cannot {where}: {_one_line(exc)}") from None
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < 1:
            raise RunError("the Ray cluster has no CPUs to run episodes on; start a node with some (ray start)")
        if workers > cpus:
            note(f"--workers {workers} is more than the Ray cluster's {cpus} CPUs; running {cpus}")
        yield min(workers, cpus)
    finally:
        if ours:
            ray.shutdown()


class EpisodeActor:
    """The body of one Ray actor: builds its kit once, then runs one episode per call.

    Args:
        config: The run's configuration.
        make_kit: Builds the kit (see :data:`KitFactory`). What it raises is kept for
            :meth:`ready`, so the driver reports it as a worker that failed to start instead of
            Ray failing every call.
    """

    def __init__(self, config: EvalConfig, make_kit: KitFactory) -> None:
        self.kit: EpisodeKit | None = None
        self.fatal: str | None = None
        try:
            self.kit = make_kit(config)
        except Exception:
            self.fatal = traceback.format_exc()

    def ready(self) -> str | None:
        """None once the kit is built; otherwise the traceback of what stopped it."""
        return self.fatal

    def run(self, seed: int, rerun: bool) -> tuple[EpisodeRecord, bytes | None]:
        """One episode's record and, with ``rerun``, the bytes of its recording."""
        assert self.kit is not None, "run() before a successful start"
        if not rerun:
            return self.kit.run(seed, None), None
        with tempfile.TemporaryDirectory(prefix="apeloop-rerun-") as tmp:
            record = self.kit.run(seed, Path(tmp))
            return record, (Path(tmp) / f"{seed}.rrd").read_bytes()

    def close(self) -> None:
        """Close the kit (the estimator's process exits, the environment closes)."""
        if self.kit is not None:
            self.kit.close()
            self.kit = None


class _Actor(Slot):
    """One actor as the driver sees it: its handle, its ``ready()`` call until that answers,
    and the ``run()`` call of the episode it runs."""

    def __init__(self, actor: Any) -> None:
        super().__init__()
        self.actor = actor
        self.starting: Any = actor.ready.remote()
        self.call: Any = None


def _crash_cause(ray: Any, exc: BaseException) -> tuple[str, str]:
    """Failure class and message of an actor that died, or whose episode raised."""
    if isinstance(exc, ray.exceptions.RayTaskError):  # the actor lives; its state may not
        cause = getattr(exc, "cause", None) or exc
        return "worker_crashed", f"the episode raised in its worker: {type(cause).__name__}: {_one_line(cause)}"
    return "worker_crashed", f"worker process exited ({type(exc).__name__}: {_one_line(exc)})"


class _Actors:
    """Ray actors, one CPU each, as a :class:`~harness.eval.scheduling.WorkerPool`; the driver
    writes the rerun recordings the actors send back."""

    def __init__(self, ray: Any, config: EvalConfig, factory: KitFactory, rerun_dir: Path | None) -> None:
        self.ray, self.config, self.factory, self.rerun_dir = ray, config, factory, rerun_dir
        self.actor_class = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(EpisodeActor)

    def spawn(self) -> _Actor:
        return _Actor(self.actor_class.remote(self.config, self.factory))

    def send(self, slot: _Actor, seed: int) -> None:
        slot.call = slot.actor.run.remote(seed, self.rerun_dir is not None)

    def events(self, pool: Sequence[_Actor]) -> dict[_Actor, Event]:
        pending = [r for s in pool for r in (s.starting, s.call) if r is not None]
        done = set(self.ray.wait(pending, num_returns=1, timeout=0.05)[0]) if pending else set()
        return {s: e for s in pool if (e := self._collect(s, done)) is not None}

    def _collect(self, slot: _Actor, done: set[Any]) -> Event | None:
        """The outcome of the slot's finished call, if one finished (each call's one outcome is
        taken here)."""
        ray = self.ray
        if slot.starting is not None and slot.starting in done:
            ref, slot.starting = slot.starting, None
            try:
                fatal = ray.get(ref)
            except ray.exceptions.RayError as exc:  # died while starting: replaced, nothing recorded
                return Event("crashed", _crash_cause(ray, exc))
            return Event("ready") if fatal is None else Event("fatal", fatal)
        if slot.call is not None and slot.call in done:
            ref, slot.call = slot.call, None
            try:
                outcome: tuple[EpisodeRecord, bytes | None] = ray.get(ref)
            except ray.exceptions.RayError as exc:
                return Event("crashed", _crash_cause(ray, exc))
            record, blob = outcome
            if blob is not None and self.rerun_dir is not None:
                self.rerun_dir.mkdir(parents=True, exist_ok=True)
                (self.rerun_dir / f"{record.seed}.rrd").write_bytes(blob)
            return Event("record", record)
        return None

    def kill(self, slot: _Actor) -> None:
        self.ray.kill(slot.actor)

    def stop(self, pool: Sequence[_Actor]) -> None:
        """Ask every actor to close its kit (5 s at most), then kill them all."""
        closing = [s.actor.close.remote() for s in pool]
        if closing:
            self.ray.wait(closing, num_returns=len(closing), timeout=5.0)
        for s in pool:
            with contextlib.suppress(Exception):
                self.ray.kill(s.actor)


def run_ray(
    config: EvalConfig,
    seeds: list[int],
    workers: int,
    episode_timeout: float = 120.0,
    startup_timeout: float = 600.0,
    rerun_dir: Path | None = None,
    make_kit: KitFactory | None = None,
) -> Iterator[EpisodeRecord]:
    """Yield one record per seed (in completion order), running ``workers`` Ray actors
    (:func:`~harness.eval.scheduling.schedule` watches and replaces them).

    Needs a connection to Ray (:func:`ray_session`, or the caller's ``ray.init``).

    Args:
        config: The run's configuration (each actor builds its task, estimator and policy).
        seeds: Episodes to run.
        workers: Actors (at most one per seed), one CPU each.
        episode_timeout: Seconds an episode may take, from the moment its call is made.
        startup_timeout: Seconds an actor may take to get ready (scheduled, built, warmed up);
            outside every episode's watchdog.
        rerun_dir: Where the driver writes the actors' rerun recordings (None: none).
        make_kit: Builds each actor's kit (None: :func:`~harness.eval.workers.open_kit`).
    """
    backend = _Actors(import_ray(), config, make_kit or open_kit, rerun_dir)
    yield from schedule(backend, seeds, workers, episode_timeout, startup_timeout)
