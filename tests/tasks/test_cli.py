"""The tasks' subcommands (tasks.cli): their options, their wiring and a cheap import."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from harness.contract import COMMANDS
from tasks import cli

pytestmark = pytest.mark.unit


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="apeloop")
    cli.register(parser.add_subparsers(dest="command", required=True))
    return parser


def test_registered_as_the_tasks_command() -> None:
    assert COMMANDS.get("tasks") is cli.register


def test_importing_the_commands_loads_no_simulator() -> None:
    code = (
        "import sys, tasks, tasks.cli; print(sorted(m for m in ('mani_skill', 'sapien', 'torch') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_options_and_defaults() -> None:
    args = _parser().parse_args(["demo"])
    assert (args.out, args.episodes, args.seed, args.func) == ("runs/demo", 3, 0, cli._cmd_demo)
    args = _parser().parse_args(["demo", "--out", "x", "--episodes", "2", "--seed", "5"])
    assert (args.out, args.episodes, args.seed) == ("x", 2, 5)
    args = _parser().parse_args(["bench-tasks"])
    assert (args.resets, args.steps, args.repeats, args.json) == (5, 200, 3, None)
    assert args.func is cli._cmd_bench_tasks
    with pytest.raises(SystemExit):
        _parser().parse_args(["demo", "--episodes", "many"])


def test_demo_prints_every_episode(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from tasks import demo

    calls: list[tuple[Path, int, int]] = []
    record = {
        "seed": 4,
        "instance": "drawer/test/1",
        "target_part": "drawer_1",
        "object_pixels": 10,
        "visible_ratio": {},
    }

    def fake_run(out: Path, episodes: int = 3, seed: int = 0) -> dict[str, Any]:
        calls.append((out, episodes, seed))
        return {"OpenDrawer-v2": [record]}

    monkeypatch.setattr(demo, "run", fake_run)
    args = _parser().parse_args(["demo", "--out", "d", "--episodes", "1", "--seed", "4"])
    assert args.func(args) == 0
    assert calls == [(Path("d"), 1, 4)]
    out = capsys.readouterr().out
    assert "OpenDrawer-v2 seed=4 drawer/test/1 target=drawer_1 pixels=10" in out and "wrote d/summary.json" in out


def test_bench_tasks_prints_and_writes_json(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from tasks import bench

    results = {"PushCube-v1": {"reset_render_s": 0.5, "steps_per_s": 100.0}}
    monkeypatch.setattr(bench, "run", lambda resets, steps, repeats: results | {"args": [resets, steps, repeats]})
    monkeypatch.setattr(bench, "format_table", lambda r: "TABLE")
    path = tmp_path / "bench.json"
    args = _parser().parse_args(["bench-tasks", "--resets", "1", "--steps", "2", "--repeats", "3", "--json", str(path)])
    assert args.func(args) == 0
    assert capsys.readouterr().out.strip() == "TABLE"
    assert json.loads(path.read_text())["args"] == [1, 2, 3]
