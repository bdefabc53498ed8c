"""The Ray backend (``apeloop eval --backend ray``) on a local cluster of two CPUs: the same
records as the multiprocessing backend, resume across backends either way, an actor that dies
or hangs recorded as a worker that does, and a killed driver that loses and duplicates nothing.

The cluster is started once for the module (a few seconds); the tests that need it skip where
Ray is not installed. They carry the ``sim`` tier: they run episodes (the stand-in ones too)
in processes that take seconds to start."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from harness.cli import main
from harness.eval import ray_workers
from harness.eval.config import EvalConfig, RunError, episode_seeds
from harness.eval.records import EpisodeRecord, scan_records
from harness.eval.runner import run_eval
from harness.eval.workers import EpisodeKit, open_kit
from tests.harness.eval.test_merge_sim import TIMING_FIELDS

TASK = "OpenLaptop-v2"  # the oracle's laptop episodes: the cheapest the suite runs
CRASH, HANG = 13, 14
CONFIG = EvalConfig(TASK, "oracle")


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A local Ray cluster of two CPUs, shared by the module's tests; yields its address."""
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


class _StandIn:
    """A kit without a simulator: answers at once, except that seed 13 kills its process and
    seed 14 never answers; with a rerun directory it writes a recording there."""

    def run(self, seed: int, rerun_dir: Path | None) -> EpisodeRecord:
        if seed == CRASH:
            os._exit(5)
        if seed == HANG:
            time.sleep(3600)
        if rerun_dir is not None:
            (rerun_dir / f"{seed}.rrd").write_bytes(f"recording of {seed}".encode())
        timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}
        return EpisodeRecord(seed=seed, success=True, failure=None, error=None, timing=timing)

    def close(self) -> None:
        pass


def _stand_in_kit(config: EvalConfig) -> Any:
    return _StandIn()


def _cannot_start(config: EvalConfig) -> Any:
    raise FileNotFoundError("no such checkpoint")


@dataclasses.dataclass
class _CrashOnce:
    """A real kit whose worker exits in its first attempt at ``seed`` (the marker file says it
    happened): an attempt Ray made again would run the episode, and its record would show it."""

    kit: EpisodeKit
    seed: int
    marker: Path

    def run(self, seed: int, rerun_dir: Path | None) -> EpisodeRecord:
        if seed == self.seed and not self.marker.exists():
            self.marker.touch()
            os._exit(5)
        return self.kit.run(seed, rerun_dir)

    def close(self) -> None:
        self.kit.close()


def _crash_once_kit(config: EvalConfig, seed: int, marker: Path) -> Any:
    return _CrashOnce(open_kit(config), seed, marker)


def _lines(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]


def _untimed(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if k not in TIMING_FIELDS}


def _raw_seeds(out: Path) -> list[int]:
    """Every complete line's seed, duplicates included."""
    path = out / "episodes.jsonl"
    if not path.exists():
        return []
    return [json.loads(line)["seed"] for line in path.read_bytes().split(b"\n")[:-1] if line.strip()]


@pytest.mark.unit
def test_without_ray_the_backend_is_refused_naming_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails as if it were not installed
    with pytest.raises(RunError, match=r"needs Ray, which is not installed: pip install 'apeloop\[ray\]'$"):
        run_eval(EvalConfig(TASK, "oracle", episodes=1), tmp_path / "run", workers=1, backend="ray")
    assert not (tmp_path / "run").exists()


@pytest.mark.unit
@pytest.mark.parametrize(
    "extra, message",
    [
        (["--backend", "dask"], "unknown backend 'dask'; choose one of ['mp', 'ray']"),
        (["--address", "head:6379"], "--address head:6379 names a Ray cluster; it needs --backend ray"),
        (["--backend", "ray", "--workers", "0"], "--workers must be >= 1, got 0"),
    ],
)
def test_bad_backend_options_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    out = tmp_path / "run"
    assert main(["eval", "--task", TASK, "--estimator", "oracle", "--out", str(out), "--quiet", *extra]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert message in line and not out.exists()


@pytest.mark.unit
def test_an_address_where_no_cluster_listens_is_refused_at_once() -> None:
    with socket.socket() as sock:  # a port nothing listens on once it is closed
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(RunError, match=rf"cannot join the Ray cluster at 127.0.0.1:{port}: Connection refused"):
        ray_workers._check_reachable(f"127.0.0.1:{port}")
    ray_workers._check_reachable("auto")  # Ray's own forms are left to Ray


@pytest.mark.sim
def test_every_seed_gets_one_record_when_actors_die_or_hang(cluster: str) -> None:
    seeds = [1, 2, CRASH, 3, HANG, 4]
    records = list(ray_workers.run_ray(CONFIG, seeds, workers=2, episode_timeout=2.0, make_kit=_stand_in_kit))
    by_seed = {r.seed: r for r in records}
    assert sorted(by_seed) == sorted(seeds) and len(records) == len(seeds)
    assert by_seed[CRASH].failure == "worker_crashed" and (by_seed[CRASH].error or "").startswith(
        "worker process exited (ActorDiedError: "
    )
    assert by_seed[HANG].failure == "worker_timeout" and by_seed[HANG].error == "episode exceeded the 2 s watchdog"
    assert all(by_seed[s].success and by_seed[s].failure is None for s in (1, 2, 3, 4))  # the run went on
    assert by_seed[HANG].timing == {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0, "episode_s": 0.0}


@pytest.mark.sim
def test_an_actor_that_cannot_start_is_one_line_naming_the_cause(cluster: str) -> None:
    with pytest.raises(RunError, match=r"failed to start: FileNotFoundError: no such checkpoint$"):
        list(ray_workers.run_ray(CONFIG, [1], workers=1, make_kit=_cannot_start))


@pytest.mark.sim
def test_the_driver_writes_the_actors_recordings(cluster: str, tmp_path: Path) -> None:
    rerun_dir = tmp_path / "rerun"
    records = list(ray_workers.run_ray(CONFIG, [5, 6], workers=2, rerun_dir=rerun_dir, make_kit=_stand_in_kit))
    assert sorted(r.seed for r in records) == [5, 6]
    assert {p.name: p.read_bytes() for p in rerun_dir.iterdir()} == {
        "5.rrd": b"recording of 5",
        "6.rrd": b"recording of 6",
    }


@pytest.mark.sim
def test_the_same_records_through_both_backends_and_resume_across_them(cluster: str, tmp_path: Path) -> None:
    one, two = (EvalConfig(TASK, "oracle", episodes=n, seed=4) for n in (1, 2))
    a, b = tmp_path / "mp-then-ray", tmp_path / "ray-then-mp"
    run_eval(one, a, workers=1)  # multiprocessing, resumed with Ray
    run_eval(two, a, workers=1, backend="ray")
    run_eval(one, b, workers=1, backend="ray")  # Ray, resumed with multiprocessing
    run_eval(two, b, workers=1)
    ra, rb = _lines(a), _lines(b)  # the first seed: mp against Ray; the second: Ray against mp
    assert [r["seed"] for r in ra] == [r["seed"] for r in rb] == episode_seeds(4, 2)
    assert [_untimed(r) for r in ra] == [_untimed(r) for r in rb]
    assert all(r["success"] for r in ra)  # the oracle opens the lids: the records are not trivial
    for name in ("config.json", "estimator.json"):  # the backend is no part of the run
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert _untimed(sa) == _untimed(sb)  # provenance included


@pytest.mark.sim
def test_a_worker_that_dies_in_an_episode_leaves_one_record_of_it(
    cluster: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config, out = EvalConfig(TASK, "oracle", episodes=2, seed=4), tmp_path / "run"
    seeds, marker = episode_seeds(4, 2), tmp_path / "crashed-once"
    monkeypatch.setattr(ray_workers, "open_kit", functools.partial(_crash_once_kit, seed=seeds[0], marker=marker))
    run_eval(config, out, workers=1, backend="ray")
    assert marker.exists()
    assert sorted(_raw_seeds(out)) == sorted(seeds)  # on disk, once each: Ray ran nothing again
    records = {r.seed: r for r in scan_records(out / "episodes.jsonl").records}
    crashed = records[seeds[0]]
    assert crashed.failure == "worker_crashed" and not crashed.success
    assert (crashed.error or "").startswith("worker process exited (ActorDiedError: ")
    assert records[seeds[1]].success  # run by the actor that replaced it


@pytest.mark.sim
def test_a_killed_driver_loses_and_duplicates_nothing(cluster: str, tmp_path: Path) -> None:
    out, n, k = tmp_path / "run", 3, 1
    args = [
        sys.executable, "-m", "harness.cli", "eval", "--task", TASK, "--estimator", "oracle",
        "--episodes", str(n), "--seed", "4", "--out", str(out), "--quiet",
        "--workers", "1", "--backend", "ray", "--address", cluster,
    ]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while len(_raw_seeds(out)) < k and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # with the next episode in flight on the cluster
    proc.wait()
    kept = [r.seed for r in scan_records(out / "episodes.jsonl").records]
    assert k <= len(kept) < n
    done = subprocess.run(args, capture_output=True, timeout=600)  # the same command resumes
    assert done.returncode == 0, done.stderr[-2000:]
    assert sorted(_raw_seeds(out)) == sorted(episode_seeds(4, n))
    assert _raw_seeds(out)[: len(kept)] == kept  # what was recorded before the kill is kept as it was
