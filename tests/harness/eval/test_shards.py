"""Shards of a run (``apeloop eval --shard I/N``): the split, the spec, the configuration, and a
shard directory's resume. No simulator: the episodes are synthetic."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from harness.cli import main
from harness.eval import runner
from harness.eval.config import EvalConfig, RunError, Shard, episode_seeds, parse_shard, run_seeds
from harness.eval.records import scan_records
from tests.harness.eval.synthetic import fake_episodes

pytestmark = pytest.mark.unit


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> list[list[int]]:
    return fake_episodes(monkeypatch)


# --- the split ----------------------------------------------------------------------------------


@pytest.mark.parametrize("episodes", [1, 2, 5, 6, 7, 31])
def test_the_shards_cover_every_episode_exactly_once(episodes: int) -> None:
    seeds = episode_seeds(3, episodes)
    for count in range(1, episodes + 1):
        parts = [Shard(i, count).select(seeds) for i in range(count)]
        assert sorted(s for p in parts for s in p) == sorted(seeds)  # every seed, none twice
        assert max(map(len, parts)) - min(map(len, parts)) <= 1  # as even as can be
        for i, part in enumerate(parts):  # the documented rule: episode j goes to shard j mod count
            assert part == [seeds[j] for j in range(episodes) if j % count == i]


def test_a_shard_is_prefix_stable_in_the_episode_count() -> None:
    """A run with more episodes adds to the end of each shard and moves no episode."""
    for count in (1, 2, 3, 4):
        for n in range(count, 20):
            for i in range(count):
                small = run_seeds(EvalConfig("OpenDrawer-v2", "oracle", episodes=n, shard=Shard(i, count)))
                large = run_seeds(EvalConfig("OpenDrawer-v2", "oracle", episodes=n + 7, shard=Shard(i, count)))
                assert large[: len(small)] == small


def test_run_seeds_of_an_unsharded_run_are_its_episode_seeds() -> None:
    assert run_seeds(EvalConfig("OpenDrawer-v2", "oracle", episodes=6, seed=2)) == episode_seeds(2, 6)
    config = EvalConfig("OpenDrawer-v2", "oracle", episodes=6, seed=2, shard=Shard(1, 4))
    assert run_seeds(config) == [episode_seeds(2, 6)[1], episode_seeds(2, 6)[5]]


# --- the spec and the configuration ---------------------------------------------------------------


@pytest.mark.parametrize("spec, shard", [("0/1", Shard(0, 1)), ("2/3", Shard(2, 3)), (" 7 / 10 ", Shard(7, 10))])
def test_a_shard_spec_parses(spec: str, shard: Shard) -> None:
    assert parse_shard(spec) == shard and str(shard) == f"{shard.index}/{shard.count}"


@pytest.mark.parametrize(
    "spec, fragment",
    [
        ("3/2", "index must be below the count (shards 0 to 1)"),
        ("2/2", "index must be below the count"),
        ("0/0", "count must be at least 1"),
        ("a/b", "expected INDEX/COUNT"),
        ("-1/2", "expected INDEX/COUNT"),
        ("1/3/4", "expected INDEX/COUNT"),
        ("1", "expected INDEX/COUNT"),
        ("", "expected INDEX/COUNT"),
        ("1.0/2", "expected INDEX/COUNT"),
        ("\u0661/\u0663", "expected INDEX/COUNT"),  # Arabic-Indic digits: int() would take them
    ],
)
def test_a_bad_shard_spec_is_a_clear_error(spec: str, fragment: str) -> None:
    with pytest.raises(RunError) as info:
        parse_shard(spec)
    assert str(info.value).startswith(f"--shard {spec!r}: ") and fragment in str(info.value)


@pytest.mark.parametrize(
    "shard, fragment",
    [
        ({"index": 3, "count": 2}, "need 0 <= index < count"),
        ({"index": -1, "count": 2}, "need 0 <= index < count"),
        ({"index": 0, "count": 7}, "7 shards of 6 episodes would leave some empty"),
        ({"index": True, "count": 2}, "two whole numbers"),
        ({"index": 0, "count": 2.0}, "two whole numbers"),
        ({"index": 0}, "two whole numbers"),
        ([0, 2], "two whole numbers"),
        ("0/2", "two whole numbers"),
    ],
)
def test_a_bad_shard_in_a_configuration_is_refused(shard: Any, fragment: str) -> None:
    with pytest.raises(RunError, match="shard") as info:
        EvalConfig("OpenDrawer-v2", "oracle", episodes=6, shard=shard)
    assert fragment in str(info.value)


def test_the_shard_round_trips_through_config_json_and_an_unsharded_config_has_none() -> None:
    config = EvalConfig("OpenDrawer-v2", "oracle", episodes=6, shard=Shard(1, 3))
    stored = json.loads(json.dumps(config.to_dict()))
    assert stored["shard"] == {"index": 1, "count": 3}
    back = EvalConfig.from_dict(stored)
    assert back == config and isinstance(back.shard, Shard)
    # an unsharded run's config.json is what apeloop wrote before shards (older readers refuse unknown keys)
    assert "shard" not in EvalConfig("OpenDrawer-v2", "oracle").to_dict()
    assert EvalConfig.from_dict(EvalConfig("OpenDrawer-v2", "oracle").to_dict()).shard is None


@pytest.mark.parametrize(
    "shard, fragment",
    [("3/2", "index must be below"), ("a/b", "expected INDEX/COUNT"), ("0/0", "at least 1"), ("0/7", "leave some")],
)
def test_a_bad_shard_on_the_command_line_is_one_line_before_any_output(
    shard: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    argv = ["eval", "--task", "OpenDrawer-v2", "--estimator", "oracle", "--episodes", "6", "--shard", shard]
    assert main([*argv, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("apeloop eval: error:") and fragment in err[0]
    assert not out.exists()


# --- a shard's run and resume ---------------------------------------------------------------------


def test_a_shard_runs_only_its_episodes(tmp_path: Path, fake: list[list[int]]) -> None:
    out = tmp_path / "shard1"
    config = EvalConfig("OpenDrawer-v2", "oracle", episodes=7, seed=1, shard=Shard(1, 3))
    summary = runner.run_eval(config, out)
    mine = [episode_seeds(1, 7)[i] for i in (1, 4)]
    assert fake == [mine]
    assert [r.seed for r in scan_records(out / "episodes.jsonl").records] == mine
    assert summary.episodes == 2 and summary.provenance["seeds"] == mine
    assert json.loads((out / "config.json").read_text())["shard"] == {"index": 1, "count": 3}
    assert summary.provenance["config"]["shard"] == {"index": 1, "count": 3}


def test_a_shard_directory_resumes_only_as_the_same_shard(tmp_path: Path, fake: list[list[int]]) -> None:
    out = tmp_path / "shard0"
    config = EvalConfig("OpenDrawer-v2", "oracle", episodes=6, shard=Shard(0, 3))
    runner.run_eval(config, out)
    before = (out / "episodes.jsonl").read_bytes()
    for other, fragment in [
        (Shard(1, 3), "holds this run as shard 0/3, not shard 1/3"),
        (Shard(0, 2), "holds this run as shard 0/3, not shard 0/2"),
        (None, "holds this run as shard 0/3, not no shard"),
    ]:
        with pytest.raises(RunError, match="a shard resumes only as the same shard") as info:
            runner.run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=6, shard=other), out)
        assert fragment in str(info.value)
    with pytest.raises(RunError, match="another run"):  # another run altogether keeps the old message
        runner.run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=6, seed=5, shard=Shard(0, 3)), out)
    assert (out / "episodes.jsonl").read_bytes() == before
    # the same shard resumes: nothing to do; with more episodes, only the shard's new seeds run
    fake.clear()
    runner.run_eval(config, out)
    runner.run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=9, shard=Shard(0, 3)), out)
    assert fake == [[], [episode_seeds(0, 9)[6]]]
    # and an unsharded run's directory does not resume as a shard
    whole = tmp_path / "whole"
    runner.run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=6), whole)
    with pytest.raises(RunError, match="holds this run as no shard, not shard 0/3"):
        runner.run_eval(config, whole)
