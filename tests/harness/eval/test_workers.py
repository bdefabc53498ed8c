"""The worker pool's watchdog, with stand-in workers instead of simulators: every seed gets
exactly one record, a dead worker's episode is ``worker_crashed``, a hung one's
``worker_timeout``, and the pool keeps going with fresh workers."""

from __future__ import annotations

import os
import time
from multiprocessing.connection import Connection
from pathlib import Path

import pytest

from harness.eval.config import EvalConfig, RunError
from harness.eval.records import EpisodeRecord
from harness.eval.workers import THREAD_VARS, preload_modules, run_parallel, worker_context

pytestmark = pytest.mark.unit

CRASH, HANG = 13, 14


def _stand_in(config: EvalConfig, conn: Connection, rerun_dir: Path | None) -> None:
    """Answers at once, except that seed 13 kills the process and seed 14 never answers."""
    conn.send(("ready", None))
    while (seed := conn.recv()) is not None:
        if seed == CRASH:
            os._exit(5)
        if seed == HANG:
            time.sleep(3600)
        timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}
        conn.send(("record", EpisodeRecord(seed=seed, success=True, failure=None, error=None, timing=timing)))


def _cannot_start(config: EvalConfig, conn: Connection, rerun_dir: Path | None) -> None:
    conn.send(("fatal", "Traceback (most recent call last):\n  ...\nFileNotFoundError: no such checkpoint\n"))


CONFIG = EvalConfig("OpenDrawer-v2", "oracle")


def test_every_seed_gets_one_record_and_faults_are_classified() -> None:
    seeds = [1, 2, CRASH, 3, HANG, 4]
    records = list(run_parallel(CONFIG, seeds, workers=2, episode_timeout=3.0, worker_main=_stand_in))
    by_seed = {r.seed: r for r in records}
    assert sorted(by_seed) == sorted(seeds) and len(records) == len(seeds)
    assert by_seed[CRASH].failure == "worker_crashed" and "exited with code 5" in (by_seed[CRASH].error or "")
    assert by_seed[HANG].failure == "worker_timeout" and "3 s watchdog" in (by_seed[HANG].error or "")
    assert all(by_seed[s].success and by_seed[s].failure is None for s in (1, 2, 3, 4))


def test_one_worker_runs_every_seed_in_order() -> None:
    records = list(run_parallel(CONFIG, [5, 6, 7], workers=1, episode_timeout=30.0, worker_main=_stand_in))
    assert [r.seed for r in records] == [5, 6, 7]


def test_a_worker_that_cannot_start_is_one_line_naming_the_cause() -> None:
    with pytest.raises(RunError, match=r"failed to start: FileNotFoundError: no such checkpoint$"):
        list(run_parallel(CONFIG, [1], workers=1, worker_main=_cannot_start))


def _reports_its_thread_pools(config: EvalConfig, conn: Connection, rerun_dir: Path | None) -> None:
    """Answers every seed with a record whose error holds the process's thread variables."""
    conn.send(("ready", None))
    while (seed := conn.recv()) is not None:
        pools = ",".join(f"{k}={os.environ.get(k)}" for k in THREAD_VARS)
        timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}
        conn.send(("record", EpisodeRecord(seed=seed, success=True, failure=None, error=pools, timing=timing)))


def test_workers_run_one_thread_pools_unless_the_user_set_them(monkeypatch: pytest.MonkeyPatch) -> None:
    for k in THREAD_VARS:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")  # the user's own setting is kept
    (record,) = run_parallel(CONFIG, [1], workers=1, episode_timeout=30.0, worker_main=_reports_its_thread_pools)
    assert record.error == "OMP_NUM_THREADS=1,OPENBLAS_NUM_THREADS=1,MKL_NUM_THREADS=3"
    assert "OMP_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"  # the driver's own unchanged


def _reports_what_it_started_with(config: EvalConfig, conn: Connection, rerun_dir: Path | None) -> None:
    """Answers with its parent process, whether apeloop's task module was already imported when
    it started, the driver-set variable APELOOP_TEST_VAR and whether the driver's added module
    path reached it."""
    import sys

    preloaded = "tasks.base" in sys.modules
    conn.send(("ready", None))
    while (seed := conn.recv()) is not None:
        path = "/apeloop/test/path" in sys.path
        said = f"parent={os.getppid()},preloaded={preloaded},var={os.environ.get('APELOOP_TEST_VAR')},path={path}"
        timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}
        conn.send(("record", EpisodeRecord(seed=seed, success=True, failure=None, error=said, timing=timing)))


def test_workers_fork_from_the_server_and_see_the_drivers_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    import multiprocessing.forkserver

    worker_context()  # the server runs (started by an earlier test, or now)
    monkeypatch.setenv("APELOOP_TEST_VAR", "set after the server started")
    monkeypatch.syspath_prepend("/apeloop/test/path")
    (record,) = run_parallel(CONFIG, [1], workers=1, episode_timeout=60.0, worker_main=_reports_what_it_started_with)
    server = multiprocessing.forkserver._forkserver._forkserver_pid
    assert record.error == f"parent={server},preloaded=True,var=set after the server started,path=True"
    assert server != os.getpid() and all(
        m in preload_modules() for m in ("tasks.open_drawer", "tasks.open_laptop", "policies.grasp_pull")
    )
