"""``apeloop eval --report-to``: what wandb and TensorBoard receive agrees with the run's files, a
tracker that fails is one warning and never changes a record, a bad name fails before any
episode, and the libraries are imported only when asked for. No simulator: the episodes are the
reference's recorded drawer episodes (and one estimator failure), replayed."""

from __future__ import annotations

import gzip
import json
import struct
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pytest

from harness.cli import main
from harness.eval import runner, tracking_backends
from harness.eval.config import EvalConfig, RunError, episode_index, episode_seeds
from harness.eval.records import EpisodeRecord
from harness.eval.tracking import parse_report_to
from harness.eval.tracking_backends import Backend, RunFiles
from tests.harness.eval.synthetic import fake_episodes

pytestmark = pytest.mark.unit

REFERENCE = Path(__file__).parents[2] / "fixtures" / "reference" / "records.jsonl.gz"


def _reference() -> dict[int, dict[str, Any]]:
    """The noisy oracle's recorded drawer episodes (seeds 0 to 2 of run seed 0), by seed."""
    with gzip.open(REFERENCE, "rt") as fh:
        rows = [json.loads(line) for line in fh]
    return {
        r["record"]["seed"]: r["record"]
        for r in rows
        if r["task"] == "OpenDrawer-v2" and r["estimator"].startswith("noisy-oracle")
    }


def _record(seed: int, reference: Mapping[int, dict[str, Any]]) -> EpisodeRecord:
    """A reference episode with made-up timings; past the reference, an estimator failure."""
    timing = {"estimate_s": 0.01 * (seed + 1), "policy_s": 0.02, "sim_s": 0.3 + 0.1 * seed, "episode_s": 0.5 + seed}
    if seed in reference:
        return EpisodeRecord.from_dict({**reference[seed], "timing": timing})
    return EpisodeRecord(seed, False, "estimator_failure", "model exploded", timing, "drawer/test/9", "drawer_1")


@pytest.fixture
def asked(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    """Replay the reference's episodes; returns the seed lists each run asked for."""
    asked = fake_episodes(monkeypatch)
    reference = _reference()

    def records(config: EvalConfig, seeds: list[int], *args: Any, **kwargs: Any) -> Iterator[EpisodeRecord]:
        asked.append(list(seeds))
        yield from (_record(s, reference) for s in seeds)

    monkeypatch.setattr(runner, "_records", records)
    return asked


def _eval(out: Path, episodes: int, *extra: str) -> int:
    argv = ["eval", "--task", "OpenDrawer-v2", "--estimator", "oracle", "--episodes", str(episodes), "--seed", "0"]
    return main([*argv, "--workers", "0", "--out", str(out), "--quiet", *extra])


def _lines(out: Path) -> dict[int, dict[str, Any]]:
    """``episodes.jsonl`` as written, by episode index."""
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    return {episode_index(0, r["seed"]): r for r in records}


def _expected(raw: Mapping[str, Any], key: str) -> Any:
    """What a row's ``key`` must hold for the record ``raw``: its value at that path, or for
    ``target/<error>`` the target part's (or its joint's) error."""
    if key.startswith("target/"):
        name, errors, target = key.removeprefix("target/"), raw.get("errors"), raw["target_part"]
        if errors is None:
            return None
        section = (
            errors["parts"]
            if name in ("rotation_error_deg", "translation_error_m", "front_error_m")
            else errors["joints"]
        )
        return section.get(target, {}).get(name)
    value: Any = raw
    for part in key.split("/"):
        value = value[part]
    return value


def _check_row(row: Mapping[str, Any], raw: Mapping[str, Any], index: int) -> None:
    """A logged row agrees with its line of ``episodes.jsonl`` and carries what it must."""
    assert row["index"] == index
    for key, value in row.items():
        if key != "index" and value is not None:
            expected = _expected(raw, key)
            assert value == (pytest.approx(expected, rel=1e-6) if isinstance(expected, float) else expected), key
    scalars = {k for k, v in raw.items() if isinstance(v, int | float | str)}  # None: not logged per episode
    assert scalars | {f"timing/{k}" for k in raw["timing"]} <= set(row)
    if raw.get("errors") is not None:
        assert {"target/rotation_error_deg", "target/translation_error_m", "target/axis_angle_error_deg"} <= set(row)


# --- TensorBoard --------------------------------------------------------------------------------------


def _events(out: Path) -> Any:
    pytest.importorskip("tensorboard", reason="needs apeloop[tracking] (scripts/setup.sh installs it)")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(out / "tensorboard"), size_guidance={"scalars": 0, "tensors": 0})
    acc.Reload()
    return acc


def _text(acc: Any, tag: str) -> str:
    return str(acc.Tensors(f"{tag}/text_summary")[-1].tensor_proto.string_val[0].decode())


def _json_text(acc: Any, tag: str) -> Any:
    """The JSON a text summary holds in a fenced block."""
    return json.loads(_text(acc, tag).removeprefix("```json\n").removesuffix("\n```"))


def test_tensorboard_mirrors_the_records_and_the_summary(
    asked: list[list[int]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("tensorboard", reason="needs apeloop[tracking] (scripts/setup.sh installs it)")
    out = tmp_path / "run"
    assert _eval(out, 4, "--report-to", "tensorboard") == 0
    assert "warning" not in capsys.readouterr().err
    acc, lines = _events(out), _lines(out)
    rows: dict[int, dict[str, Any]] = {}
    for tag in acc.Tags()["scalars"]:
        if tag.startswith("episode/"):
            for event in acc.Scalars(tag):
                rows.setdefault(event.step, {"index": event.step})[tag.removeprefix("episode/")] = event.value
    assert sorted(rows) == sorted(lines) == [0, 1, 2, 3]
    for index, row in rows.items():
        raw = lines[index]
        for key, value in row.items():  # float32 in the event file
            if key != "index":
                assert value == pytest.approx(float(_expected(raw, key)), rel=1e-6, abs=1e-9), (index, key)
        numbers = {k for k, v in raw.items() if isinstance(v, int | float) and k != "seed"}
        assert numbers | {f"timing/{k}" for k in raw["timing"]} <= set(row)
        assert ("target/rotation_error_deg" in row) == (raw.get("errors") is not None)
    assert [e.step for e in acc.Scalars("episode/success")] == [0, 1, 2, 3]
    outcomes = [e.tensor_proto.string_val[0].decode() for e in acc.Tensors("episode/outcome/text_summary")]
    assert "seed 3, drawer/test/9, target drawer_1: failed: estimator_failure (model exploded)" in outcomes
    summary = json.loads((out / "summary.json").read_text())
    assert acc.Scalars("run/success_rate")[-1].value == pytest.approx(summary["success_rate"])
    lo, hi = summary["success_ci95"]
    assert acc.Scalars("run/success_ci95/low")[-1].value == pytest.approx(lo)
    assert acc.Scalars("run/success_ci95/high")[-1].value == pytest.approx(hi)
    assert acc.Scalars("run/success_rate")[-1].step == 4
    assert _json_text(acc, "run/summary") == {k: v for k, v in summary.items() if k != "provenance"}
    provenance = _json_text(acc, "run/provenance")
    assert provenance["git_revision"] == summary["provenance"]["git_revision"] and provenance["seed_count"] == 4
    config = _json_text(acc, "run/config")
    assert config["config"] == json.loads((out / "config.json").read_text())


def test_a_resumed_run_logs_only_its_new_episodes_and_says_so(
    asked: list[list[int]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("tensorboard", reason="needs apeloop[tracking] (scripts/setup.sh installs it)")
    out = tmp_path / "run"
    assert _eval(out, 2, "--report-to", "tensorboard") == 0
    first = set((out / "tensorboard").iterdir())
    capsys.readouterr()
    assert _eval(out, 4, "--report-to", "tensorboard") == 0
    err = capsys.readouterr().err
    assert "logged the 2 episodes this invocation ran; the 2 recorded before it" in err and "warning" not in err
    acc = _events(out)  # the directory gathers both invocations: every episode once
    assert [e.step for e in acc.Scalars("episode/success")] == [0, 1, 2, 3]
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    steps = set()
    for path in set((out / "tensorboard").iterdir()) - first:
        new = EventAccumulator(str(path), size_guidance={"scalars": 0})
        new.Reload()
        if "episode/success" in new.Tags()["scalars"]:
            steps |= {e.step for e in new.Scalars("episode/success")}
    assert steps == {2, 3}


def test_a_run_that_stops_keeps_what_was_logged(
    asked: list[list[int]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("tensorboard", reason="needs apeloop[tracking] (scripts/setup.sh installs it)")
    replay = runner._records

    def stopping(*args: Any, **kwargs: Any) -> Iterator[EpisodeRecord]:
        records = replay(*args, **kwargs)
        yield next(records)
        yield next(records)
        raise RunError("the disk is full")

    monkeypatch.setattr(runner, "_records", stopping)
    out = tmp_path / "run"
    assert _eval(out, 4, "--report-to", "tensorboard") == 2
    acc = _events(out)
    assert [e.step for e in acc.Scalars("episode/success")] == [0, 1] == sorted(_lines(out))
    assert "run/success_rate" not in acc.Tags()["scalars"]  # no summary was written, none is logged


# --- wandb (offline) ---------------------------------------------------------------------------------


def _wandb_records(path: Path) -> Iterator[Any]:
    """The records of a ``.wandb`` file: a LevelDB-style log of 32 KiB blocks, each chunk a
    7-byte header (CRC, length, kind: 1 full, 2 first, 3 middle, 4 last) after a 7-byte file header."""
    from wandb.proto import wandb_internal_pb2

    data, block, pos, buf = path.read_bytes(), 32768, 7, b""
    assert data[:4] == b":W&B"
    while pos + 7 <= len(data):
        left = block - pos % block
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        if left < 7 or (length == 0 and kind == 0):  # the block's zero padding
            pos += left
            continue
        chunk, pos = data[pos + 7 : pos + 7 + length], pos + 7 + length
        buf = chunk if kind in (1, 2) else buf + chunk
        if kind in (1, 4):
            record = wandb_internal_pb2.Record()
            record.ParseFromString(buf)
            yield record


def _wandb_updates(path: Path, kind: str) -> dict[str, Any]:
    """Every ``summary`` or ``config`` update of a run, the last value of each key."""
    out: dict[str, Any] = {}
    for record in _wandb_records(path):
        if record.WhichOneof("record_type") == kind:
            for item in getattr(record, kind).update:
                out["/".join(item.nested_key) or item.key] = json.loads(item.value_json)
    return out


def test_wandb_offline_mirrors_the_records_and_the_summary(
    asked: list[list[int]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("wandb", reason="needs apeloop[tracking] (scripts/setup.sh installs it)")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_PROJECT", raising=False)
    for name in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):  # nothing outside the test's directory
        monkeypatch.setenv(name, str(tmp_path / name.lower()))
    out = tmp_path / "run"
    assert _eval(out, 4, "--report-to", "wandb", "--report-to", "tensorboard", "--report-project", "apeloop-test") == 0
    assert "warning" not in capsys.readouterr().err
    assert [e.step for e in _events(out).Scalars("episode/success")] == [0, 1, 2, 3]  # both, side by side
    (run_dir,) = (out / "wandb").glob("offline-run-*")
    (table_file,) = (run_dir / "files" / "media" / "table").glob("episodes_*.table.json")
    table = json.loads(table_file.read_text())
    lines = _lines(out)
    rows = [dict(zip(table["columns"], data, strict=True)) for data in table["data"]]
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    for row in rows:
        _check_row(row, lines[row["index"]], row["index"])
    assert rows[3]["failure"] == "estimator_failure" and rows[3]["target/rotation_error_deg"] is None
    (log,) = run_dir.glob("run-*.wandb")
    summary, logged = json.loads((out / "summary.json").read_text()), _wandb_updates(log, "summary")
    assert logged["run/success_rate"] == summary["success_rate"] and logged["run/episodes"] == 4
    assert [logged["run/success_ci95/low"], logged["run/success_ci95/high"]] == summary["success_ci95"]
    assert logged["run/metrics/rotation_error_deg/median"] == summary["metrics"]["rotation_error_deg"]["median"]
    config = _wandb_updates(log, "config")
    run_config = next(r.run for r in _wandb_records(log) if r.WhichOneof("record_type") == "run")
    assert run_config.project == "apeloop-test"
    initial = {item.key: json.loads(item.value_json) for item in run_config.config.update}
    assert {k: initial[k] for k in json.loads((out / "config.json").read_text())} == json.loads(
        (out / "config.json").read_text()
    )
    assert initial["estimator_options"] == json.loads((out / "estimator.json").read_text())
    assert config["provenance"]["git_revision"] == summary["provenance"]["git_revision"]
    history = [r.history for r in _wandb_records(log) if r.WhichOneof("record_type") == "history"]
    episodes = [{"/".join(i.nested_key) or i.key: json.loads(i.value_json) for i in h.item} for h in history]
    episodes = [e for e in episodes if "episode/index" in e]
    assert [e["episode/index"] for e in episodes] == [0, 1, 2, 3]
    for e in episodes:
        row = {k.removeprefix("episode/"): v for k, v in e.items() if k.startswith("episode/")}
        _check_row(row, lines[row["index"]], row["index"])


# --- failures ----------------------------------------------------------------------------------------


class _Exploding(Backend):
    """A backend that starts, then raises at every call (a full disk)."""

    def __init__(self, run: RunFiles) -> None:
        self.run = run

    def episode(self, index: int, row: dict[str, Any]) -> None:
        raise OSError(28, "No space left on device")

    def finish(self, summary: Mapping[str, Any] | None) -> None:
        raise OSError(28, "No space left on device")


def _unreachable(run: RunFiles) -> Backend:
    raise ConnectionError("wandb.ai unreachable")


def _files(out: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in out.iterdir() if p.is_file() and p.name != ".lock"}


@pytest.mark.parametrize(
    "target, fault, fragment",
    [
        ("tensorboard", "exploding", "OSError: [Errno 28] No space left on device"),
        ("wandb", "unreachable", "ConnectionError: wandb.ai unreachable"),
        ("wandb", "missing", "pip install 'apeloop[tracking]'"),
    ],
)
def test_a_failing_tracker_is_one_warning_and_changes_no_record(
    target: str,
    fault: str,
    fragment: str,
    asked: list[list[int]],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _eval(tmp_path / "plain", 4) == 0
    capsys.readouterr()
    if fault == "missing":  # the package is not installed: its import fails
        monkeypatch.setitem(sys.modules, "wandb", None)
    else:
        monkeypatch.setitem(tracking_backends.BACKENDS, target, _Exploding if fault == "exploding" else _unreachable)
    assert _eval(tmp_path / "tracked", 4, "--report-to", target) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if line.startswith("apeloop eval: warning:")]
    assert len(warnings) == 1, err
    assert f"--report-to {target}" in warnings[0] and fragment in warnings[0] and "the run goes on" in warnings[0]
    assert _files(tmp_path / "tracked") == _files(tmp_path / "plain")
    assert asked == [episode_seeds(0, 4), episode_seeds(0, 4)]


@pytest.mark.parametrize(
    "value, fragment",
    [
        ("wandb,mlflow", "--report-to 'mlflow': no such tracker. Choose from wandb, tensorboard"),
        ("tensorbord", "did you mean 'tensorboard'?"),
        (",", "names no tracker"),
    ],
)
def test_an_unknown_tracker_fails_before_any_episode(
    value: str, fragment: str, asked: list[list[int]], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert _eval(out, 4, "--report-to", value) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("apeloop eval: error:") and fragment in err[0]
    assert asked == [] and not out.exists()


def test_report_to_takes_a_comma_list_or_a_repeated_flag() -> None:
    assert parse_report_to(None) == ()
    assert parse_report_to(["wandb,tensorboard"]) == ("wandb", "tensorboard")
    assert parse_report_to(["tensorboard", " wandb , tensorboard"]) == ("tensorboard", "wandb")


def test_no_tracker_no_tracking_files(asked: list[list[int]], tmp_path: Path) -> None:
    assert _eval(tmp_path / "run", 2) == 0
    assert not (tmp_path / "run" / "wandb").exists() and not (tmp_path / "run" / "tensorboard").exists()


def test_importing_the_cli_imports_no_tracking_library() -> None:
    code = (
        "import sys, harness.cli, harness.eval.tracking; harness.cli.build_parser(); "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('wandb', 'tensorboard')"
        " or m.startswith('torch.utils.tensorboard')))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "[]"


def test_the_episode_index_inverts_the_seeds() -> None:
    for seed in (0, 3, 2**31 - 1):
        assert [episode_index(seed, s) for s in episode_seeds(seed, 50)] == list(range(50))
