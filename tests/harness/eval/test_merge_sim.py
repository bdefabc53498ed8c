"""A run done whole and done as shards then merged are the same run, on the simulator."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from harness.cli import main
from harness.eval.config import EvalConfig
from harness.eval.runner import run_eval

pytestmark = pytest.mark.sim

TIMING_FIELDS = {"timing"}
"""What legitimately differs between two runs of the same episodes: seconds measured (an
episode's ``timing`` and the summary's medians of them). The summary's provenance differs only
by ``merged_from``, the merge's own record of its shards: here every shard ran this checkout on
this machine, so its code provenance (estimator, git revision, versions, python) agrees."""


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_run_done_whole_equals_its_shards_merged(tmp_path: Path) -> None:
    config = EvalConfig("OpenDrawer-v2", "oracle", episodes=6, seed=0)
    run_eval(config, tmp_path / "whole")
    shards = [tmp_path / f"shard{i}" for i in range(3)]
    for i, d in enumerate(shards):  # as the jobs of an array would, through the command line
        argv = ["eval", "--task", config.task, "--estimator", "oracle", "--episodes", "6", "--seed", "0"]
        assert main([*argv, "--shard", f"{i}/3", "--out", str(d), "--quiet", "--workers", "0"]) == 0
    assert main(["merge", *map(str, shards), "--out", str(tmp_path / "merged")]) == 0
    whole, merged = tmp_path / "whole", tmp_path / "merged"

    a, b = _lines(whole / "episodes.jsonl"), _lines(merged / "episodes.jsonl")
    assert [r["seed"] for r in a] == [r["seed"] for r in b]  # the unsharded order
    assert all(set(r["timing"]) == {"estimate_s", "policy_s", "sim_s", "episode_s"} for r in b)
    assert [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in a] == [
        {k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in b
    ]
    assert sum(r["success"] for r in a) > 0  # the oracle opens drawers: the records are not trivial

    for name in ("config.json", "estimator.json"):
        assert (merged / name).read_bytes() == (whole / name).read_bytes(), name
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (whole, merged))
    assert set(sa) == set(sb) and set(sa["timing"]) == set(sb["timing"])
    assert {k: v for k, v in sa.items() if k not in TIMING_FIELDS | {"provenance"}} == {
        k: v for k, v in sb.items() if k not in TIMING_FIELDS | {"provenance"}
    }
    merged_from = sb["provenance"].pop("merged_from")
    assert sa["provenance"] == sb["provenance"]
    assert [(m["shard"], m["episodes"]) for m in merged_from] == [("0/3", 2), ("1/3", 2), ("2/3", 2)]
