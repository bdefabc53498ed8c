"""Reading ``episodes.jsonl`` back and resuming a run from it: by seed, never by count; a torn
last line is cut off, a bad complete line is an error naming file:line, a duplicated seed keeps
its first record. No simulator: the episodes are synthetic."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from harness.eval import runner
from harness.eval.config import EvalConfig, episode_seeds
from harness.eval.records import EpisodeRecord, RecordLog, ResultsError, scan_records
from tasks.kits import DRAWER

pytestmark = pytest.mark.unit

TIMING = {"estimate_s": 0.1, "policy_s": 0.2, "sim_s": 0.3, "episode_s": 0.6}


def _record(seed: int, success: bool = False, error: str | None = None) -> EpisodeRecord:
    return EpisodeRecord(seed, success, None if success else "missed_handle", error, dict(TIMING))


def _line(seed: int, success: bool = False, error: str | None = None) -> bytes:
    return (json.dumps(_record(seed, success, error).to_dict()) + "\n").encode()


def _seeds(log: RecordLog) -> list[int]:
    return [r.seed for r in log.records]


# --- scan_records -------------------------------------------------------------------------------


def test_a_missing_or_empty_file_holds_no_records(tmp_path: Path) -> None:
    assert scan_records(tmp_path / "episodes.jsonl") == RecordLog([], 0, False, [])
    (tmp_path / "episodes.jsonl").write_bytes(b"")
    assert scan_records(tmp_path / "episodes.jsonl") == RecordLog([], 0, False, [])


def test_a_complete_file_is_read_in_file_order(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    data = _line(4) + _line(0, True) + b"\n" + _line(2)  # an empty line is skipped
    path.write_bytes(data)
    log = scan_records(path)
    assert _seeds(log) == [4, 0, 2] and log.records[1].success
    assert log.valid_bytes == len(data) and not log.torn_tail and log.duplicates == []
    assert log.records[0] == EpisodeRecord.from_dict(json.loads(_line(4)))


def test_a_torn_last_line_is_dropped_and_reported(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    prefix = _line(0) + _line(1)
    path.write_bytes(prefix + _line(2)[:25])  # killed while writing seed 2
    log = scan_records(path)
    assert _seeds(log) == [0, 1] and log.torn_tail
    assert log.valid_bytes == len(prefix)
    assert log.notes(path) == [f"{path}: dropped a torn last line (an interrupted write)"]


def test_a_last_line_without_its_newline_is_torn_even_if_it_parses(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    prefix = _line(0)
    path.write_bytes(prefix + _line(1).rstrip(b"\n"))
    log = scan_records(path)
    assert _seeds(log) == [0] and log.torn_tail and log.valid_bytes == len(prefix)


def test_trailing_whitespace_is_not_a_torn_line(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    prefix = _line(0)
    path.write_bytes(prefix + b"  ")
    log = scan_records(path)
    assert _seeds(log) == [0] and not log.torn_tail and log.valid_bytes == len(prefix)


def test_a_torn_line_alone(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    path.write_bytes(b'{"seed": 0, "succ')
    assert scan_records(path) == RecordLog([], 0, True, [])


@pytest.mark.parametrize(
    "bad",
    [
        b'{"seed": 1, "success": tr\n',  # not JSON
        b"\xff\xfe not utf-8\n",
        b'{"seed": 1}\n',  # JSON, but not a record
        b'{"seed": "1", "success": false, "failure": null, "error": null, "timing": {}}\n',
        b"[]\n",
        b'"text"\n',
    ],
)
def test_a_bad_complete_line_is_an_error_naming_file_and_line(tmp_path: Path, bad: bytes) -> None:
    path = tmp_path / "episodes.jsonl"
    path.write_bytes(_line(0) + b"\n" + bad + _line(3))  # line 2 is empty: the bad one is line 3
    with pytest.raises(ResultsError, match=rf"{path}:3: not a valid episode record"):
        scan_records(path)
    path.write_bytes(bad + _line(3))
    with pytest.raises(ResultsError, match=rf"{path}:1: not a valid episode record"):
        scan_records(path)


@pytest.mark.parametrize("bad", [b"5\n", b"null\n"])
def test_a_non_object_line_is_an_error_naming_file_and_line(tmp_path: Path, bad: bytes) -> None:
    """JSON that is not an object (a number, null) is a bad record too, not a bare TypeError
    without file:line (a bug found here and fixed)."""
    path = tmp_path / "episodes.jsonl"
    path.write_bytes(_line(0) + bad)
    with pytest.raises(ResultsError, match=rf"{path}:2: not a valid episode record"):
        scan_records(path)


def test_a_boolean_seed_is_refused() -> None:
    """bool is an int in Python: `true` must not pass as a seed (it would equal seed 1 in the
    resume's seed set; a bug found here and fixed)."""
    with pytest.raises(ResultsError, match="bad seed"):
        EpisodeRecord.from_dict({"seed": True, "success": True, "failure": None, "error": None, "timing": {}})


def test_duplicated_seeds_keep_the_first_record(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    data = _line(2, True) + _line(0) + _line(2, False, "second copy") + _line(1) + _line(0, True) + _line(2)
    path.write_bytes(data)
    log = scan_records(path)
    assert _seeds(log) == [2, 0, 1]
    assert log.records[0].success and log.records[0].error is None  # the first copy of seed 2
    assert not log.records[1].success  # the first copy of seed 0
    assert log.duplicates == [2, 0, 2] and log.valid_bytes == len(data) and not log.torn_tail
    assert log.notes(path) == [f"{path}: dropped later copies of 3 seeds: [2, 0, 2]"]


# --- resuming a run (run_eval's resume logic; episodes are synthetic, no simulator) -----------------


@pytest.fixture
def fake_episodes(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """run_eval with the episode source replaced: records the seeds it is asked for and returns a
    successful synthetic record for each."""
    asked: list[list[int]] = []

    def records(config: EvalConfig, seeds: list[int], *args: Any, **kwargs: Any) -> Iterator[EpisodeRecord]:
        asked.append(list(seeds))
        for s in seeds:
            yield _record(s, True)

    monkeypatch.setattr(runner, "_records", records)
    monkeypatch.setattr(runner, "make_policy", lambda spec: None)  # no policy is built (its import is slow)
    monkeypatch.setattr(runner, "task_class", lambda task: SimpleNamespace(category=DRAWER))  # nor the task
    return asked


def test_resume_is_by_seed_not_by_count(tmp_path: Path, fake_episodes: list[list[int]]) -> None:
    out = tmp_path / "run"
    out.mkdir()
    path = out / "episodes.jsonl"
    # an earlier run left seeds out of order, a duplicate and a torn line
    prefix = _line(3) + _line(0) + _line(0, True, "second copy")
    path.write_bytes(prefix + _line(5)[:30])
    notes: list[str] = []
    config = EvalConfig("OpenDrawer-v2", "oracle", episodes=6, seed=0)
    wanted = episode_seeds(0, 6)
    summary = runner.run_eval(config, out, on_note=notes.append)
    todo = [s for s in wanted if s not in (3, 0)]
    assert fake_episodes == [todo]  # not wanted[2:] (a count) and not seed 5's torn copy
    assert any("torn last line" in n for n in notes) and any("later copies of 1 seeds: [0]" in n for n in notes)
    # the valid prefix is untouched, the torn tail cut off, new records appended
    data = path.read_bytes()
    assert data.startswith(prefix) and data == prefix + b"".join(_line(s, True) for s in todo)
    log = scan_records(path)
    assert _seeds(log) == [3, 0, *todo] and not log.torn_tail and log.duplicates == [0]
    assert summary.episodes == 6 and summary.successes == 4  # seeds 3 and 0 (first copy) failed
    assert summary.provenance["seeds"] == wanted
    # resuming a complete run asks for nothing and leaves the file alone
    fake_episodes.clear()
    again = runner.run_eval(config, out)
    assert fake_episodes == [[]] and path.read_bytes() == data and again.episodes == 6
    # a larger run into the same directory adds only the new seeds
    runner.run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=8, seed=0), out)
    assert fake_episodes[-1] == episode_seeds(0, 8)[6:]
    assert sorted(_seeds(scan_records(path))) == episode_seeds(0, 8)


def test_resume_counts_only_the_runs_seeds(tmp_path: Path, fake_episodes: list[list[int]]) -> None:
    """Records of seeds the run does not want count neither as done nor in the summary."""
    out = tmp_path / "run"
    out.mkdir()
    (out / "episodes.jsonl").write_bytes(_line(100) + _line(1) + _line(200))
    summary = runner.run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=3, seed=0), out)
    assert fake_episodes == [[0, 2]]
    assert summary.episodes == 3 and summary.successes == 2
