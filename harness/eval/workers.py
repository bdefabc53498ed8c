"""Episodes in worker processes, each watched by a per-episode watchdog.

Every worker owns one task environment, estimator and policy (an :class:`EpisodeKit`, built
once by :func:`open_kit`) and runs the seeds it is sent. A worker that dies during an episode (a
crash in the simulator or the estimator) or exceeds ``episode_timeout`` seconds is killed and
replaced, and that episode is recorded with failure ``worker_crashed`` or ``worker_timeout`` and
its cause; the run goes on. Records are deterministic per seed, so any number of workers gives
the same records as a serial run.

Workers are forked from a *worker server* (:func:`worker_context`): one process, started with the
driver's environment, that imports the task, policy and episode modules once (about 2.6 s of
torch, ManiSkill, SAPIEN and MuJoCo); every worker forked from it starts with them imported, and
the run starts the server before its own checks, so the two overlap. The Ray backend
(:mod:`harness.eval.ray_workers`) builds its actors with the same kit and records its faults with
the same records.
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing as mp
import multiprocessing.forkserver
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from harness.contract.estimator import Estimator
from harness.contract.policy import Policy
from harness.contract.registry import POLICIES, TASKS
from harness.eval.config import EvalConfig
from harness.eval.records import EpisodeRecord
from harness.eval.scheduling import Event, Slot, schedule

WARM_UP_SEED = 0
"""The reset a worker renders once before it is ready (every episode resets with its own seed)."""

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""The thread pools (BLAS, OpenMP) a worker process runs with one thread, unless the user set
them: the policy's IK and the simulator multiply small matrices, where more threads only
contend. Measured on 100 oracle drawer episodes (2 cores, start-up included): one worker 82 s
with the default pools, 75 s with one thread; two workers 60 s against 47 s (the median
episode's policy time 0.136 s against 0.068 s serial, with the default pools). Ray sets
``OMP_NUM_THREADS`` to an actor's CPUs itself."""


PRELOAD = ("harness.eval.episode", "harness.eval.factory")
"""The harness modules the worker server imports once for every worker (see the module doc);
:func:`preload_modules` adds those of the registered tasks and policies."""


def preload_modules() -> list[str]:
    """:data:`PRELOAD` and the module of every registered task and policy, read from the
    registries without importing them (a module that fails to import is skipped by the server)."""
    modules = list(PRELOAD)
    for registry in (TASKS, POLICIES):
        for name in registry.names():
            target = registry.target(name)
            modules.append(target.partition(":")[0] if isinstance(target, str) else target.__module__)
    return list(dict.fromkeys(modules))


_server_pools: dict[str, str | None] | None = None


def worker_context() -> Any:
    """The multiprocessing context the workers start from, with its worker server running.

    The server starts with :data:`THREAD_VARS` at one thread where unset (:func:`one_thread_pools`)
    and imports :func:`preload_modules`; it serves every later run of this process, and restarts when
    those variables change (the pools it imported were sized by them). Every worker then takes
    the driver's whole environment and ``sys.path`` as they are when the worker starts, as a
    spawned process would (:func:`_start_worker`). Where fork servers do not exist, workers are
    spawned (each imports everything itself).
    """
    global _server_pools
    if "forkserver" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    ctx = mp.get_context("forkserver")
    server = multiprocessing.forkserver._forkserver
    with one_thread_pools():
        pools = {k: os.environ.get(k) for k in THREAD_VARS}
        if _server_pools is not None and pools != _server_pools and hasattr(server, "_stop"):
            server._stop()  # the next start reads the new sizes
        ctx.set_forkserver_preload(preload_modules())
        server.ensure_running()
        _server_pools = pools
    return ctx


def _start_worker(main: WorkerMain, environ: dict[str, str], path: list[str], *args: Any) -> None:
    """A worker's first step: the driver's environment and module search path (a forked worker
    has the server's), then ``main``."""
    os.environ.clear()
    os.environ.update(environ)
    sys.path[:] = path
    main(*args)


@contextlib.contextmanager
def one_thread_pools() -> Iterator[None]:
    """Set :data:`THREAD_VARS` to 1 where unset (a process started inside inherits them), and
    restore them after."""
    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    for k in THREAD_VARS:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@dataclasses.dataclass
class EpisodeKit:
    """What a worker builds once and runs every episode with.

    Attributes:
        config: The run's configuration.
        env: The task environment.
        estimator: The estimator (in its own process unless privileged).
        policy: The policy.
    """

    config: EvalConfig
    env: Any
    estimator: Estimator
    policy: Policy

    def run(self, seed: int, rerun_dir: Path | None) -> EpisodeRecord:
        """Run one seeded episode (with ``rerun_dir``, also write its recording there)."""
        from harness.eval.episode import run_episode

        return run_episode(self.env, self.estimator, self.policy, seed, self.config, rerun_dir)

    def close(self) -> None:
        """Close the estimator (its process exits) and the environment."""
        self.estimator.close()
        self.env.close()


def open_kit(config: EvalConfig) -> EpisodeKit:
    """Build the task, the estimator (in its own process, one torch thread: the workers are the
    parallelism) and the policy, and warm them up; raises whatever building them raises."""
    from harness.eval.factory import make_policy, make_task_env, open_estimator

    env = make_task_env(config)
    estimator = open_estimator(
        config.estimator, timeout=config.estimator_timeout, python=config.estimator_python, threads=1
    )
    policy = make_policy(config.policy)
    # Start-up work outside the episodes' watchdog: the first render compiles the camera's
    # shaders, the estimator loads its weights.
    env.reset(seed=WARM_UP_SEED)
    env.unwrapped.capture()
    estimator.prepare(env.unwrapped.category.name)
    return EpisodeKit(config, env, estimator, policy)


def _worker_main(config: EvalConfig, conn: Connection, rerun_dir: Path | None) -> None:
    """Build and warm up the worker's :class:`EpisodeKit`, say ready, then run the seeds sent."""
    try:
        kit = open_kit(config)
    except Exception:
        conn.send(("fatal", traceback.format_exc()))
        return
    conn.send(("ready", None))
    try:
        while True:
            seed = conn.recv()
            if seed is None:
                break
            conn.send(("record", kit.run(seed, rerun_dir)))
    finally:
        kit.close()


WorkerMain = Callable[[EvalConfig, Connection, "Path | None"], None]
"""A worker's body: send ``("ready", None)`` once set up (or ``("fatal", text)``), then answer
every seed it receives with ``("record", EpisodeRecord)``; ``None`` tells it to stop."""


class _Worker(Slot):
    """A worker process and the driver's end of its pipe."""

    def __init__(self, config: EvalConfig, ctx: Any, rerun_dir: Path | None, main: WorkerMain) -> None:
        super().__init__()
        self.conn, child = ctx.Pipe()
        with one_thread_pools():
            environ = dict(os.environ)
        args = (main, environ, list(sys.path), config, child, rerun_dir)
        self.proc = ctx.Process(target=_start_worker, args=args, daemon=True)
        self.proc.start()
        child.close()

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(timeout=5)
        self.conn.close()


class _Processes:
    """Worker processes forked from the worker server, as a :class:`WorkerPool`."""

    def __init__(self, config: EvalConfig, rerun_dir: Path | None, main: WorkerMain) -> None:
        self.config, self.rerun_dir, self.main = config, rerun_dir, main
        self.ctx = worker_context()

    def spawn(self) -> _Worker:
        return _Worker(self.config, self.ctx, self.rerun_dir, self.main)

    def send(self, slot: _Worker, seed: int) -> None:
        slot.conn.send(seed)

    def events(self, pool: Sequence[_Worker]) -> dict[_Worker, Event]:
        news: dict[_Worker, Event] = {}
        for w in pool:
            kind = None
            if w.conn.poll(0.05):
                try:
                    kind, payload = w.conn.recv()
                except (EOFError, OSError):  # the pipe closed: the process is gone
                    kind = "dead"
                if kind != "dead":
                    news[w] = Event(kind, payload)
                    continue
            if kind == "dead" or not w.proc.is_alive():
                w.proc.join(timeout=5)
                news[w] = Event("crashed", ("worker_crashed", f"worker process exited with code {w.proc.exitcode}"))
        if not news:
            time.sleep(0.01)
        return news

    def kill(self, slot: _Worker) -> None:
        slot.kill()

    def stop(self, pool: Sequence[_Worker]) -> None:
        for w in pool:
            try:
                if w.proc.is_alive():
                    w.conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        for w in pool:
            w.proc.join(timeout=5)
            w.kill()


def run_parallel(
    config: EvalConfig,
    seeds: list[int],
    workers: int,
    episode_timeout: float = 120.0,
    startup_timeout: float = 600.0,
    rerun_dir: Path | None = None,
    worker_main: WorkerMain = _worker_main,
) -> Iterator[EpisodeRecord]:
    """Yield one record per seed (in completion order), running ``workers`` processes
    (:func:`~harness.eval.scheduling.schedule` watches and replaces them).

    Args:
        config: The run's configuration (each worker builds its task, estimator and policy).
        seeds: Episodes to run.
        workers: Processes (at most one per seed).
        episode_timeout: Seconds an episode may take, from the moment its seed is sent.
        startup_timeout: Seconds a worker may take to get ready (build, render once, load the
            estimator's weights); outside every episode's watchdog.
        rerun_dir: Where workers write rerun recordings (None: none).
        worker_main: The workers' body (tests replace it; see :data:`WorkerMain`).
    """
    yield from schedule(_Processes(config, rerun_dir, worker_main), seeds, workers, episode_timeout, startup_timeout)
