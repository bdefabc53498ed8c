"""The report's per-object table (harness.analysis.objects): it agrees with a count made here
from the raw episode lines, and appears only for runs over several user objects."""

from __future__ import annotations

import gzip
import json
import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.analysis.objects import (
    NO_OBJECT,
    against_oracle,
    against_oracle_markdown,
    object_breakdown,
    objects_markdown,
    spans_user_objects,
)
from harness.cli import main
from harness.contract.types import ArticulationEstimate
from harness.eval.config import EvalConfig, episode_seeds
from harness.eval.records import SCHEMA_VERSION, EpisodeRecord, Run
from harness.eval.rundir import load_run
from harness.eval.summary import summarize_run
from harness.metrics import ArticulationErrors, JointErrors, PartErrors
from tests.harness.analysis.counting import wilson

pytestmark = pytest.mark.unit

REFERENCE = Path(__file__).parents[2] / "fixtures" / "reference" / "records.jsonl.gz"
TIMING = {"estimate_s": 0.1, "policy_s": 0.2, "sim_s": 0.3, "episode_s": 0.6}
OBJECTS = ("urdf/10040", "urdf/10211", "urdf/9960")
FAILURES = ("no_ik_solution", "missed_grasp", "estimator_failure", "timeout")


def _laptop_truth() -> ArticulationEstimate:
    with gzip.open(REFERENCE, "rt") as fh:
        rows = [json.loads(line) for line in fh]
    row = next(r for r in rows if r["record"]["target_part"] == "lid")  # a laptop's
    return ArticulationEstimate.from_dict(row["record"]["ground_truth"])


def _records(instances: list[str | None], seed: int = 0) -> list[EpisodeRecord]:
    """One record per instance: a seeded mix of successes, failure classes, errors and episodes
    without an estimate (or without an instance: a worker that died before the reset)."""
    rng = np.random.default_rng(seed)
    gt = _laptop_truth()
    out = []
    for s, instance in zip(episode_seeds(0, len(instances)), instances, strict=True):
        success = bool(rng.uniform() < 0.6)
        failure = None if success else str(rng.choice(FAILURES))
        errors = None
        if failure != "estimator_failure" and instance is not None:
            parts = {p.name: PartErrors(float(rng.uniform(0, 30)), float(rng.uniform(0, 0.2))) for p in gt.parts}
            errors = ArticulationErrors(parts, {"lid": JointErrors(1.0, 0.01, 0.05)})
        out.append(
            EpisodeRecord(
                s,
                success,
                failure,
                None,
                TIMING,
                instance=instance,
                target_part=None if instance is None else "lid",
                ground_truth=None if instance is None else gt,
                errors=errors,
            )
        )
    return out


def _write_run(d: Path, records: list[EpisodeRecord], estimator: str = "oracle") -> Path:
    d.mkdir(parents=True)
    config = EvalConfig("OpenLaptop-v2", estimator, episodes=len(records), asset="/tmp/laptops")
    provenance = {"schema_version": SCHEMA_VERSION, "seeds": [r.seed for r in records]}
    summary = summarize_run(records, config, provenance)
    (d / "summary.json").write_text(json.dumps(summary.to_dict()))
    (d / "episodes.jsonl").write_text("".join(json.dumps(r.to_dict()) + "\n" for r in records))
    return d


def _count(episodes: Path) -> dict[str, dict[str, Any]]:
    """Per object, from the raw JSON lines: episodes, successes, failures and target medians."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for line in episodes.read_text().splitlines():
        d = json.loads(line)
        groups.setdefault(d.get("instance") or NO_OBJECT, []).append(d)

    def median(eps: list[dict[str, Any]], key: str) -> float:
        values = []
        for d in eps:
            part = (d.get("errors") or {}).get("parts", {}).get(d.get("target_part"))
            values.append(math.inf if part is None else part[key])
        return float(np.median(values))

    return {
        name: {
            "episodes": len(eps),
            "successes": sum(d["success"] for d in eps),
            "failures": Counter(d["failure"] for d in eps if d["failure"]),
            "rot": median(eps, "rotation_error_deg"),
            "trans": median(eps, "translation_error_m"),
        }
        for name, eps in groups.items()
    }


def _table(report: str) -> list[list[str]]:
    section = report.split("## Success per object", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| OpenLaptop-v2")]
    return [[c.strip() for c in line.strip("|").split("|")] for line in rows]


def test_the_per_object_table_agrees_with_a_count_from_the_records(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    instances: list[str | None] = [str(rng.choice(OBJECTS)) for _ in range(57)]
    instances[5] = instances[40] = None  # two workers died before their reset
    runs = [
        _write_run(tmp_path / "oracle", _records(instances, 0)),
        _write_run(tmp_path / "mean-pose", _records(instances, 1), "mean-pose"),
    ]
    out = tmp_path / "report"
    assert main(["report", *map(str, runs), "--out", str(out)]) == 0
    table = _table((out / "report.md").read_text())
    assert len(table) == 2 * (len(OBJECTS) + 1)
    for run in runs:
        expected = _count(run / "episodes.jsonl")
        rows = [r for r in table if r[1] == load_run(run).summary.estimator]
        assert [r[2] for r in rows] == [*sorted(OBJECTS), NO_OBJECT]  # by id, the unknown last
        assert sum(int(r[3]) for r in rows) == len(instances)
        for _, _, name, episodes, success, ci, failures, rot, trans in rows:
            want = expected[name]
            n, k = want["episodes"], want["successes"]
            assert int(episodes) == n and float(success) == pytest.approx(k / n, abs=5e-4)
            lo, hi = wilson(k, n)
            assert ci == f"{lo:.3f}-{hi:.3f}"
            cells = [] if failures == "-" else [x.rsplit(" ", 1) for x in failures.split(", ")]
            got = Counter({c: int(v) for c, v in cells})
            assert got == want["failures"]
            for cell, value in ((rot, want["rot"]), (trans, want["trans"])):
                assert cell == ("inf" if value == math.inf else f"{value:.4g}")


def test_the_breakdown_counts_every_episode_once() -> None:
    records = _records(["urdf/b", "urdf/a", "urdf/b", None, "urdf/a", "urdf/a"])
    run = Run(Path("runs/x"), summarize_run(records, EvalConfig("OpenLaptop-v2", "oracle", episodes=6), {}), records)
    rows = object_breakdown(run)
    assert [(r["object"], r["episodes"]) for r in rows] == [("urdf/a", 3), ("urdf/b", 2), (NO_OBJECT, 1)]
    assert sum(r["successes"] for r in rows) == run.summary.successes
    merged: Counter[str] = Counter()
    for r in rows:
        merged.update(r["failures"])
    assert merged == Counter(run.summary.failures)
    assert rows[-1]["rotation_error_deg"] == math.inf  # no estimate: +inf, as the summary counts it


@pytest.mark.parametrize(
    "instances",
    [
        ["laptop/test/3", "laptop/test/17", "laptop/test/3"],  # procedural
        ["urdf/notebook"] * 3,  # one user object
        ["urdf/notebook", "laptop/test/3", "urdf/other"],  # not all user objects
        [None, "urdf/notebook", None],
    ],
)
def test_no_per_object_section_unless_several_user_objects(tmp_path: Path, instances: list[str | None]) -> None:
    records = _records(instances)
    run = load_run(_write_run(tmp_path / "run", records))
    assert not spans_user_objects(run) and objects_markdown([run]) == []
    out = tmp_path / "report"
    assert main(["report", str(tmp_path / "run"), "--out", str(out)]) == 0
    assert "Success per object" not in (out / "report.md").read_text()


def _outcomes(per_object: dict[str, list[bool]], failure: str) -> list[EpisodeRecord]:
    """Records of the given successes per object (a failure class ``failure`` otherwise)."""
    flat = [(o, ok) for o, oks in per_object.items() for ok in oks]
    return [
        EpisodeRecord(s, ok, None if ok else failure, None, TIMING, instance=o, target_part="lid")
        for s, (o, ok) in zip(episode_seeds(0, len(flat)), flat, strict=True)
    ]


def test_objects_the_oracle_cannot_open_are_named_and_left_out_of_the_estimator_s_rate(tmp_path: Path) -> None:
    oracle = {"urdf/10040": [True] * 20, "urdf/10211": [True] * 19 + [False], "urdf/9960": [True] * 10 + [False] * 10}
    dicart = {"urdf/10040": [True] * 15 + [False] * 5, "urdf/10211": [True] * 19 + [False], "urdf/9960": [False] * 20}
    runs = [
        load_run(_write_run(tmp_path / "oracle", _outcomes(oracle, "timeout"))),
        load_run(_write_run(tmp_path / "dicart", _outcomes(dicart, "missed_grasp"), estimator="dicart")),
    ]
    rows, total = against_oracle(runs[1], runs[0])
    assert [(r["object"], r["oracle"], r["estimator"], r["feasible"]) for r in rows] == [
        ("urdf/10040", (20, 20), (15, 20), True),
        ("urdf/10211", (19, 20), (19, 20), True),
        ("urdf/9960", (10, 20), (0, 20), False),  # 50 %, Wilson upper 0.70 < 95 %: the policy's limit
    ]
    # one failure in a few episodes does not mark an object; a rate shown to be below 95 % does
    few = {"urdf/10040": [True] * 12 + [False], "urdf/10211": [True] * 15 + [False] * 5}
    oracle_few = load_run(_write_run(tmp_path / "few", _outcomes(few, "no_ik_solution")))
    assert [r["feasible"] for r in against_oracle(oracle_few, oracle_few)[0]] == [True, False]
    assert rows[0]["ratio"] == pytest.approx(0.75) and rows[1]["ratio"] == pytest.approx(1.0)
    assert rows[2]["oracle_failures"] == {"timeout": 10} and rows[0]["failures"] == {"missed_grasp": 5}
    assert total["estimator"] == (34, 40) and total["oracle"] == (39, 40) and total["infeasible"] == ["urdf/9960"]
    assert total["ratio"] == pytest.approx((34 / 40) / (39 / 40))
    md = "\n".join(against_oracle_markdown(runs))
    assert (
        "| OpenLaptop-v2 | dicart | urdf/9960 | 10/20 | 0/20 | 0 | missed_grasp 20 | policy_infeasible (timeout 10) |"
        in md
    )
    assert (
        "on the feasible objects 34/40 against the oracle's 39/40 (ratio 0.8718); policy_infeasible, left out: urdf/9960"
        in md
    )
    out = tmp_path / "report"
    assert main(["report", str(tmp_path / "oracle"), str(tmp_path / "dicart"), "--out", str(out)]) == 0
    assert "## Success per object against the oracle" in (out / "report.md").read_text()
    # without an oracle run on the same objects there is no such section
    assert against_oracle_markdown(runs[1:]) == []
