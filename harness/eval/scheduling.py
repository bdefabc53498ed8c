"""The one scheduling loop of a run's workers, whatever runs them (processes on this machine,
:mod:`harness.eval.workers`; Ray actors, :mod:`harness.eval.ray_workers`).

A backend is a :class:`WorkerPool`: it starts a worker, hands it a seed, reports what its workers
said (ready, a record, died, could not start) and kills or stops them. The loop gives each ready
worker the next seed, watches every episode (``episode_timeout`` from the moment its seed was
sent) and every start-up (``startup_timeout``), replaces a worker that died or was cut while seeds
wait for it, records the episode it held as ``worker_crashed`` or ``worker_timeout`` with its
cause, and gives up when workers die more often than the run could need.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Sequence
from typing import Any, Protocol, TypeVar

from harness.eval.config import RunError
from harness.eval.records import EpisodeRecord


@dataclasses.dataclass(eq=False)  # compared by identity
class Slot:
    """One worker as the loop sees it.

    Attributes:
        born: When it was started (monotonic seconds).
        ready: Whether it said it is ready for seeds.
        seed: The episode it runs, if any.
        started: When that episode's seed was sent.
    """

    born: float = dataclasses.field(default_factory=time.monotonic)
    ready: bool = False
    seed: int | None = None
    started: float = 0.0


S = TypeVar("S", bound=Slot)


@dataclasses.dataclass(frozen=True)
class Event:
    """What one worker said: ``ready``; ``record`` (payload: its EpisodeRecord); ``crashed``
    (payload: the failure class and message); ``fatal`` (payload: why it could not start,
    its traceback's text), which ends the run."""

    kind: str
    payload: Any = None


class WorkerPool(Protocol[S]):
    """What a backend does for :func:`schedule`."""

    def spawn(self) -> S:
        """Start one worker (it says ``ready`` when it is)."""
        ...

    def send(self, slot: S, seed: int) -> None:
        """Have the worker run one episode."""
        ...

    def events(self, pool: Sequence[S]) -> dict[S, Event]:
        """What the workers said since the last call, waiting a little (tens of ms) for news;
        a worker that died says ``crashed``."""
        ...

    def kill(self, slot: S) -> None: ...

    def stop(self, pool: Sequence[S]) -> None:
        """Ask every worker to finish and make sure they are gone."""
        ...


def schedule(
    backend: WorkerPool[S],
    seeds: Sequence[int],
    workers: int,
    episode_timeout: float,
    startup_timeout: float,
) -> Iterator[EpisodeRecord]:
    """Yield one record per seed (in completion order), on at most ``workers`` workers (never
    more than seeds). See the module's docstring."""
    queue = list(seeds)
    respawns = 0
    pool: list[S] = []
    try:
        pool = [backend.spawn() for _ in range(min(workers, len(queue)))]
        while queue or any(s.seed is not None for s in pool):
            for s in pool:
                if s.ready and s.seed is None and queue:
                    s.seed, s.started = queue.pop(0), time.monotonic()
                    backend.send(s, s.seed)
            news = backend.events(pool)
            retired: list[S] = []
            for i, s in enumerate(pool):
                event = news.get(s, Event(""))
                kind, payload = event.kind, event.payload
                if kind == "ready":
                    s.ready = True
                    continue
                if kind == "record":
                    s.seed = None
                    yield payload
                    continue
                if kind == "fatal":
                    raise startup_failure(payload)
                now = time.monotonic()
                if kind == "crashed":
                    cause = payload
                elif s.seed is not None and now - s.started > episode_timeout:
                    cause = timeout_cause(episode_timeout)
                elif not s.ready and now - s.born > startup_timeout:
                    raise RunError(f"evaluation worker did not start within {startup_timeout:.0f} s")
                else:
                    continue
                respawns += 1
                if respawns > 2 * workers + len(seeds):  # every seed's worker once, and twice the pool
                    raise RunError(f"evaluation workers keep dying ({cause[1]}); giving up")
                backend.kill(s)
                if queue:  # replaced only while seeds wait for it: a cluster's worker costs a build
                    pool[i] = backend.spawn()  # in place: a run stopped at the next yield stops it too
                else:
                    retired.append(s)
                if s.seed is not None:
                    yield failed_record(s.seed, *cause)
            pool = [s for s in pool if s not in retired]
    finally:
        backend.stop(pool)


def failed_record(seed: int, failure: str, error: str) -> EpisodeRecord:
    """The record of an episode its worker did not finish (``worker_crashed``, ``worker_timeout``)."""
    timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}
    return EpisodeRecord(seed=seed, success=False, failure=failure, error=error, timing=timing)


def timeout_cause(episode_timeout: float) -> tuple[str, str]:
    """Failure class and message of an episode its watchdog cut."""
    return "worker_timeout", f"episode exceeded the {episode_timeout:.0f} s watchdog"


def startup_failure(text: str) -> RunError:
    """The error of a worker that could not build its kit (``text``: its traceback)."""
    return RunError(f"evaluation worker failed to start: {text.strip().splitlines()[-1]}")
