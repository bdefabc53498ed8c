"""Faults a run must survive, through the command line as a user meets them: kill -9 of the main
process at random moments (the resume included) and of a worker, a stopped worker, a full disk,
and a second run into the same directory. Each ends with every seed recorded exactly once."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from harness.eval.config import episode_seeds
from harness.eval.records import scan_records

pytestmark = pytest.mark.sim

TASK = "OpenLaptop-v2"


def _args(out: Path, episodes: int, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "harness.cli", "eval", "--task", TASK, "--estimator", "oracle",
        "--episodes", str(episodes), "--seed", "4", "--out", str(out), "--quiet", *extra,
    ]  # fmt: skip


def _start(out: Path, episodes: int, *extra: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        _args(out, episodes, *extra), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )


def _seeds(out: Path) -> list[int]:
    return [r.seed for r in scan_records(out / "episodes.jsonl").records]


def _raw_seeds(out: Path) -> list[int]:
    """Every complete line's seed, duplicates included (what a careless reader would count)."""
    path = out / "episodes.jsonl"
    if not path.exists():
        return []
    return [json.loads(line)["seed"] for line in path.read_bytes().split(b"\n")[:-1] if line.strip()]


def _wait(cond: object, timeout: float = 300.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():  # type: ignore[operator]
            return
        time.sleep(0.05)
    raise AssertionError("timed out waiting")


def _kill(proc: subprocess.Popen[bytes], sig: int = signal.SIGKILL) -> None:
    os.killpg(proc.pid, sig)
    proc.wait()


def _children(pid: int) -> Iterator[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    yield from (int(p) for p in out.split())


def _running(pid: int) -> bool:
    """Whether the process is on a CPU or runnable (``R`` in /proc/PID/stat), not asleep."""
    time.sleep(0.01)
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "R"


def _worker_pids(main: int) -> list[int]:
    """The evaluation workers of a run: the processes its worker server (the run's child that runs
    multiprocessing's fork server) forked, not their estimator processes."""
    servers = [p for p in _children(main) if b"forkserver" in Path(f"/proc/{p}/cmdline").read_bytes()]
    return [w for s in servers for w in _children(s)]


def test_kill_9_at_random_moments_loses_nothing_and_duplicates_nothing(tmp_path: Path) -> None:
    out, n = tmp_path / "run", 10
    rng = random.Random(7)
    kept: set[int] = set()
    for moment in range(3):
        proc = _start(out, n, "--workers", "0")
        if moment == 0:
            time.sleep(rng.uniform(0.2, 2.0))  # while it starts, before any record
        else:  # while it resumes and runs, a random moment after a new record
            n_kept = len(kept)
            _wait(lambda: len(_seeds(out)) > n_kept)  # noqa: B023  (waited on at once, inside the loop)
            time.sleep(rng.uniform(0.0, 0.6))
        _kill(proc)
        now = set(_seeds(out))
        assert kept <= now, "a kill lost records"
        kept = now
    assert len(kept) < n
    done = subprocess.run(_args(out, n, "--workers", "0"), capture_output=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert sorted(_raw_seeds(out)) == sorted(episode_seeds(4, n))  # on disk, once each
    assert json.loads((out / "summary.json").read_text())["episodes"] == n


def test_a_killed_worker_is_recorded_and_the_run_goes_on(tmp_path: Path) -> None:
    out, n = tmp_path / "run", 6
    proc = _start(out, n, "--workers", "1")
    _wait(lambda: len(_seeds(out)) >= 1)
    (worker,) = _worker_pids(proc.pid)
    # killed inside an episode: the worker is running (an idle one waits on its pipe, asleep)
    _wait(lambda: all(_running(worker) for _ in range(3)))
    held = len(_seeds(out))
    os.kill(worker, signal.SIGKILL)
    assert proc.wait(timeout=600) == 0, proc.stderr.read()[-2000:] if proc.stderr else ""
    records = scan_records(out / "episodes.jsonl").records
    assert sorted(r.seed for r in records) == sorted(episode_seeds(4, n))
    crashed = [r for r in records if r.failure == "worker_crashed"]
    assert len(crashed) == 1, f"no crash recorded for the episode the killed worker held ({held} done before)"
    assert "exited with code -9" in (crashed[0].error or "")
    assert sum(r.failure is None for r in records) >= n - 1


def test_a_stopped_worker_is_cut_by_the_watchdog_and_retried(tmp_path: Path) -> None:
    out, n = tmp_path / "run", 4
    proc = _start(out, n, "--workers", "1", "--episode-timeout", "8")
    _wait(lambda: len(_seeds(out)) >= 1)
    time.sleep(0.3)  # inside the next episode
    (worker,) = _worker_pids(proc.pid)
    os.kill(worker, signal.SIGSTOP)
    assert proc.wait(timeout=600) == 0
    records = {r.seed: r for r in scan_records(out / "episodes.jsonl").records}
    assert sorted(records) == sorted(episode_seeds(4, n))
    cut = [s for s, r in records.items() if r.failure == "worker_timeout"]
    assert len(cut) == 1 and "8 s watchdog" in (records[cut[0]].error or "")
    again = subprocess.run(_args(out, n, "--workers", "0", "--retry", "worker_timeout"), capture_output=True)
    assert again.returncode == 0, again.stderr[-2000:]
    assert b"running 1 episodes again" in again.stderr
    retried = {r.seed: r for r in scan_records(out / "episodes.jsonl").records}
    assert sorted(_raw_seeds(out)) == sorted(episode_seeds(4, n))
    assert retried[cut[0]].failure != "worker_timeout"
    assert [a["failure"] for a in retried[cut[0]].previous_attempts or []] == ["worker_timeout"]
    assert [json.loads(x)["seed"] for x in (out / "attempts.jsonl").read_text().splitlines()] == cut


def test_a_second_run_into_a_directory_in_use_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    # enough episodes that the first run cannot finish while the second starts up (an oracle
    # laptop episode takes a third of a second; the second's imports take seconds)
    first = _start(out, 1000, "--workers", "0")
    try:
        _wait(lambda: (out / "config.json").exists())
        second = subprocess.run(_args(out, 1000, "--workers", "0"), capture_output=True, text=True, timeout=300)
        assert first.poll() is None, "the first run ended before the second tried: the test proved nothing"
        assert second.returncode == 2
        (line,) = second.stderr.strip().splitlines()
        assert "is in use by pid" in line and str(first.pid) in line
    finally:
        _kill(first)
    assert len(_raw_seeds(out)) == len(set(_raw_seeds(out)))


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 100 KB tmpfs (about seven laptop episode records), or a skip where mounting is not allowed."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=100k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_a_full_disk_is_one_clear_line_and_the_run_resumes_elsewhere(small_disk: Path, tmp_path: Path) -> None:
    out, n = small_disk / "run", 12
    full = subprocess.run(_args(out, n, "--workers", "0"), capture_output=True, text=True, timeout=600)
    assert full.returncode == 2
    (line,) = full.stderr.strip().splitlines()[-1:]
    assert "No space left on device" in line and str(out) in line
    kept = _seeds(out)
    assert 0 < len(kept) < n
    moved = tmp_path / "moved"
    subprocess.run(["cp", "-r", str(out), str(moved)], check=True)
    (moved / ".lock").unlink(missing_ok=True)
    done = subprocess.run(_args(moved, n, "--workers", "0"), capture_output=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert sorted(_raw_seeds(moved)) == sorted(episode_seeds(4, n)) and _seeds(moved)[: len(kept)] == kept
