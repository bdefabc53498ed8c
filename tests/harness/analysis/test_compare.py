"""Paired comparison of runs: pairs over the seeds both runs hold, differences b - a, McNemar's
discordant counts the right way round."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from harness.analysis.compare import (
    CompareError,
    compare_pair,
    compare_runs,
    config_of,
    error_success_correlation,
    run_label,
    scene_id,
    scene_of,
    to_markdown,
)
from harness.eval.config import EvalConfig
from harness.eval.records import EpisodeRecord, Run
from harness.eval.summary import summarize_run
from harness.metrics import ArticulationErrors, JointErrors, PartErrors, spearman

pytestmark = pytest.mark.unit

TIMING = {"estimate_s": 0.1, "policy_s": 0.2, "sim_s": 0.3, "episode_s": 0.6}


def _run(
    name: str,
    episodes: dict[int, tuple[bool, float | None]],
    task: str = "OpenDrawer-v2",
    rot: dict[int, float] | None = None,
) -> Run:
    """A run of ``seed -> (success, target translation error or None for no estimate)``; the
    rotation error is ``rot[seed]`` (default 10x the translation) and the axis error 1 deg."""
    records = []
    for seed, (ok, trans) in episodes.items():
        errors = None
        if trans is not None:
            r = (rot or {}).get(seed, 10 * trans)
            errors = ArticulationErrors({"lid": PartErrors(r, trans)}, {"lid": JointErrors(1.0, 0.0, 0.0)})
        records.append(
            EpisodeRecord(seed, ok, None if ok else "missed", None, TIMING, target_part="lid", errors=errors)
        )
    summary = summarize_run(records, EvalConfig(task, name, episodes=max(1, len(records))), {})
    return Run(Path(f"runs/{name}"), summary, records)


def test_pairs_are_the_seeds_both_runs_hold() -> None:
    a = _run("oracle", {0: (True, 0.01), 1: (True, 0.02), 2: (False, 0.03), 3: (True, 0.04), 8: (False, 0.5)})
    b = _run("dummy", {9: (True, 0.9), 3: (False, 0.10), 2: (True, 0.01), 1: (False, 0.05), 0: (True, 0.02)})
    out = compare_pair(a, b)
    assert out["paired_episodes"] == 4  # seeds 0..3; 8 and 9 are in one run only
    # over the paired seeds: a succeeded on 0, 1, 3; b on 0, 2
    assert out["a"] == {"path": "runs/oracle", "estimator": "oracle", "success_rate": 0.75}
    assert out["b"] == {"path": "runs/dummy", "estimator": "dummy", "success_rate": 0.5}
    assert out["success_difference"] == pytest.approx(0.5 - 0.75)  # b - a
    assert out["task"] == "OpenDrawer-v2"
    # McNemar: a alone on seeds 1 and 3, b alone on seed 2
    assert out["mcnemar"]["a_only"] == 2 and out["mcnemar"]["b_only"] == 1
    assert out["mcnemar"]["p_value"] == pytest.approx(1.0)  # 3 discordant pairs, split 2:1
    # error differences b - a per paired seed: 0.01, 0.03, -0.02, 0.06 -> median 0.02
    d = out["error_differences"]
    assert d["translation_error_m"]["median_difference"] == pytest.approx(np.median([0.01, 0.03, -0.02, 0.06]))
    assert d["translation_error_m"]["paired"] == 4
    assert d["rotation_error_deg"]["median_difference"] == pytest.approx(10 * np.median([0.01, 0.03, -0.02, 0.06]))
    assert d["axis_angle_error_deg"] == {"median_difference": 0.0, "paired": 4}


def test_the_direction_is_b_minus_a() -> None:
    a = _run("a", {0: (False, 0.10), 1: (False, 0.20), 2: (True, 0.30)})
    b = _run("b", {0: (True, 0.01), 1: (True, 0.02), 2: (True, 0.03)})
    ab, ba = compare_pair(a, b), compare_pair(b, a)
    assert ab["success_difference"] == pytest.approx(2 / 3) and ba["success_difference"] == pytest.approx(-2 / 3)
    assert (ab["mcnemar"]["a_only"], ab["mcnemar"]["b_only"]) == (0, 2)
    assert (ba["mcnemar"]["a_only"], ba["mcnemar"]["b_only"]) == (2, 0)
    assert ab["error_differences"]["translation_error_m"]["median_difference"] == pytest.approx(-0.18)
    assert ba["error_differences"]["translation_error_m"]["median_difference"] == pytest.approx(0.18)
    assert ab["a"]["estimator"] == "a" and ab["b"]["estimator"] == "b"


def test_mcnemar_on_a_mix_of_successes() -> None:
    outcomes_a = [True, True, False, False, True, False, True, True, False, True, True, True]
    outcomes_b = [True, False, True, False, False, False, False, True, False, False, False, True]
    a = _run("a", {s: (ok, 0.01) for s, ok in enumerate(outcomes_a)})
    b = _run("b", {s: (ok, 0.01) for s, ok in enumerate(outcomes_b)})
    m = compare_pair(a, b)["mcnemar"]
    a_only = sum(x and not y for x, y in zip(outcomes_a, outcomes_b, strict=True))
    b_only = sum(y and not x for x, y in zip(outcomes_a, outcomes_b, strict=True))
    assert (m["a_only"], m["b_only"]) == (a_only, b_only) == (5, 1)
    tail = sum(math.comb(6, i) for i in range(2)) / 2**6  # two-sided exact binomial
    assert m["p_value"] == pytest.approx(2 * tail)


def test_failed_estimates_are_left_out_of_the_error_differences() -> None:
    a = _run("a", {0: (True, 0.01), 1: (False, None), 2: (True, 0.02), 3: (False, None)})
    b = _run("b", {0: (True, 0.05), 1: (True, 0.03), 2: (True, None), 3: (False, None)})
    d = compare_pair(a, b)["error_differences"]["translation_error_m"]
    assert d == {"median_difference": pytest.approx(0.04), "paired": 1}  # only seed 0 has both
    none = compare_pair(_run("a", {0: (False, None)}), _run("b", {0: (True, 0.1)}))
    assert none["error_differences"]["translation_error_m"] == {"median_difference": None, "paired": 0}


def test_runs_that_cannot_be_paired() -> None:
    a = _run("a", {0: (True, 0.01)})
    with pytest.raises(CompareError, match="cannot pair runs of different tasks: OpenDrawer-v2 vs OpenLaptop-v2"):
        compare_pair(a, _run("b", {0: (True, 0.01)}, task="OpenLaptop-v2"))
    with pytest.raises(CompareError, match="runs/a and runs/b share no seeds"):
        compare_pair(a, _run("b", {1: (True, 0.01), 2: (True, 0.01)}))


def test_error_success_correlation_across_runs() -> None:
    # three runs: the larger the median error, the lower the success rate
    good = _run("good", {0: (True, 0.01), 1: (True, 0.01), 2: (True, 0.02)})
    mid = _run("mid", {0: (True, 0.05), 1: (False, 0.06), 2: (True, 0.05)})
    bad = _run("bad", {0: (False, 0.5), 1: (False, None), 2: (False, None)})  # median +inf
    rc = error_success_correlation([good, mid, bad])
    assert rc["translation_error_m"] == pytest.approx(-1.0)
    rates = [r.summary.success_rate for r in (good, mid, bad)]
    med = [0.01, 0.05, 1e9]  # an infinite median ranks as the largest
    assert rc["translation_error_m"] == pytest.approx(spearman(med, rates))
    assert rc["axis_angle_error_deg"] is not None  # 1 deg, 1 deg, inf: tied ranks
    # a run whose errors rank the other way
    odd = _run("odd", {0: (True, 0.9), 1: (True, 0.9), 2: (True, 0.9)}, rot={0: 0.0, 1: 0.0, 2: 0.0})
    rc = error_success_correlation([good, mid, odd])
    assert rc["translation_error_m"] == pytest.approx(spearman([0.01, 0.05, 0.9], [1.0, 2 / 3, 1.0]))
    assert rc["rotation_error_deg"] == pytest.approx(spearman([0.1, 0.5, 0.0], [1.0, 2 / 3, 1.0]))


def test_compare_runs_and_markdown() -> None:
    a = _run("oracle", {0: (True, 0.01), 1: (True, 0.02), 2: (True, 0.01)})
    b = _run("noisy", {0: (False, 0.05), 1: (True, 0.06), 2: (True, 0.07)})
    c = _run("dummy", {0: (False, None), 1: (False, None), 2: (True, 0.5)})
    two = compare_runs([a, b])
    assert len(two["pairs"]) == 1 and two["rank_correlation_error_vs_success"] is None
    three = compare_runs([a, b, c])
    assert [p["b"]["estimator"] for p in three["pairs"]] == ["noisy", "dummy"]
    assert all(p["a"]["estimator"] == "oracle" for p in three["pairs"])
    assert set(three["rank_correlation_error_vs_success"]) == {
        "rotation_error_deg",
        "translation_error_m",
        "axis_angle_error_deg",
    }
    md = to_markdown(three)
    assert md.startswith("# apeloop comparison\n") and md.endswith("\n")
    assert (
        "| OpenDrawer-v2 | oracle | noisy | 3 | 1.000 | 0.667 | -0.333 | 1 | 0 | 1 | +0.0400 | +0.40 |" in md
    )  # differences 0.04, 0.04, 0.06
    assert "| OpenDrawer-v2 | oracle | dummy | 3 | 1.000 | 0.333 | -0.667 | 2 | 0 | 0.5 | +0.4900 | +4.90 |" in md
    assert "Rank correlation (Spearman)" in md
    # a comparison without finite pairs prints n/a
    none = compare_runs([a, _run("dead", {0: (False, None), 1: (False, None), 2: (False, None)})])
    assert "| n/a | n/a |" in to_markdown(none) and "Rank correlation" not in to_markdown(none)


def test_a_run_without_episodes_ranks_as_the_worst() -> None:
    """Its median error is nan (no episodes); like +inf it ranks above every finite median."""
    good = _run("good", {0: (True, 0.01), 1: (True, 0.01), 2: (True, 0.02)})
    mid = _run("mid", {0: (True, 0.05), 1: (False, 0.06), 2: (True, 0.05)})
    empty = _run("empty", {})
    assert math.isnan(empty.median_target_error("translation_error_m")) and empty.summary.success_rate == 0.0
    assert error_success_correlation([good, mid, empty])["translation_error_m"] == pytest.approx(-1.0)


def test_markdown_layout() -> None:
    result = {
        "pairs": [
            {
                "task": "T",
                "a": {"estimator": "A", "success_rate": 0.5},
                "b": {"estimator": "B", "success_rate": 0.75},
                "paired_episodes": 4,
                "success_difference": 0.25,
                "mcnemar": {"a_only": 0, "b_only": 1, "p_value": 1.0},
                "error_differences": {
                    "translation_error_m": {"median_difference": -0.012345},
                    "rotation_error_deg": {"median_difference": None},
                },
            }
        ],
        "rank_correlation_error_vs_success": {"rotation_error_deg": -0.5, "translation_error_m": None},
    }
    assert to_markdown(result) == (
        "# apeloop comparison\n"
        "\n"
        "| task | A | B | paired | success A | success B | B - A | A only | B only | McNemar p | Δ trans (m) | Δ rot (deg) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|\n"
        "| T | A | B | 4 | 0.500 | 0.750 | +0.250 | 0 | 1 | 1 | -0.0123 | n/a |\n"
        "\n"
        "Rank correlation (Spearman) across runs between median target-part error and success rate:\n"
        "\n"
        "- rotation_error_deg: -0.500\n"
        "- translation_error_m: n/a\n"
    )
    result["rank_correlation_error_vs_success"] = None
    assert to_markdown(result).endswith("| -0.0123 | n/a |\n")


def _scene_run(name: str, instances: dict[int, str], **config: object) -> Run:
    """A run whose seed i showed ``instances[i]`` (all opened), under ``config``."""
    records = [EpisodeRecord(s, True, None, None, TIMING, instance=i, target_part="lid") for s, i in instances.items()]
    cfg = EvalConfig("OpenLaptop-v2", name, episodes=len(records), **config)  # type: ignore[arg-type]
    return Run(Path(f"runs/{name}"), summarize_run(records, cfg, {"config": cfg.to_dict()}), records)


def test_runs_on_other_objects_are_not_paired_and_sensing_differences_are_said() -> None:
    procedural = _scene_run("dicart", {0: "laptop/test/3", 1: "laptop/test/7"})
    real = _scene_run("dicart", {0: "urdf/10211", 1: "urdf/9960"}, asset="/data/laptops")
    with pytest.raises(
        CompareError,
        match=r"not the same episodes: seed 0 shows 'laptop/test/3' in one and 'urdf/10211'.*2 of 2 shared seeds differ; asset none against '/data/laptops'",
    ):
        compare_pair(procedural, real)
    noisy = _scene_run("dicart", {0: "laptop/test/3", 1: "laptop/test/7"}, depth_noise="realistic")
    out = compare_pair(procedural, noisy)  # the same objects, another sensor: paired, and said
    assert out["paired_episodes"] == 2 and out["differs"] == {"depth_noise": ["none", "realistic"]}
    assert out["scene"] == "split test"
    assert [run_label(r) for r in (procedural, real, noisy)] == [
        "dicart",
        "dicart (asset laptops)",
        "dicart (depth_noise realistic)",
    ]
    md = to_markdown(compare_runs([procedural, noisy]))
    assert (
        "Objects: split test." in md and "- dicart and dicart differ in depth_noise: 'none' against 'realistic'" in md
    )


def test_the_refusal_to_pair_names_each_difference_of_objects_both_ways_round() -> None:
    """The message names every setting that chose other objects, A's value first, and says the
    rule; where no setting differs (the objects changed under the same settings) it says only the
    count."""
    train = _scene_run("a", {0: "laptop/train/3", 1: "laptop/test/7"}, split="train")
    real = _scene_run("b", {0: "urdf/10211", 1: "urdf/9960"}, asset="/data/laptops")
    with pytest.raises(CompareError) as exc:
        compare_pair(train, real)
    assert str(exc.value) == (
        "runs/a and runs/b are not the same episodes: seed 0 shows 'laptop/train/3' in one and 'urdf/10211' in the"
        " other (2 of 2 shared seeds differ; split 'train' against 'test'; asset none against '/data/laptops');"
        " runs pair only on the same objects"
    )
    with pytest.raises(CompareError) as exc:
        compare_pair(real, train)
    assert "(2 of 2 shared seeds differ; split 'test' against 'train'; asset '/data/laptops' against none);" in str(
        exc.value
    )
    before = _scene_run("a", {0: "laptop/test/3", 1: "laptop/test/7"})
    after = _scene_run("b", {0: "laptop/test/3", 1: "laptop/test/8"})
    with pytest.raises(CompareError) as exc:
        compare_pair(before, after)
    assert str(exc.value) == (
        "runs/a and runs/b are not the same episodes: seed 1 shows 'laptop/test/7' in one and 'laptop/test/8' in the"
        " other (1 of 2 shared seeds differ); runs pair only on the same objects"
    )


def _with_config(run: Run, config: dict[str, object]) -> Run:
    """``run`` as if its summary had recorded ``config`` (a summary written by an older apeloop)."""
    return dataclasses.replace(run, summary=dataclasses.replace(run.summary, provenance={"config": config}))


def test_a_run_label_says_each_setting_off_its_default() -> None:
    """The label lists the asset directory's name and every setting off its default, in order;
    a split is said without an asset, and never beside one (the asset gave the objects)."""
    instances = {0: "laptop/test/3"}
    assert run_label(_scene_run("dicart", instances, split="train")) == "dicart (split train)"
    assert run_label(_scene_run("dicart", instances, asset="/data/laptops", depth_noise="realistic", n_points=512)) == (
        "dicart (asset laptops, depth_noise realistic, n_points 512)"
    )
    old = _with_config(_scene_run("dicart", instances), {"asset": "/data/laptops", "split": "train"})
    assert run_label(old) == "dicart (asset laptops)"


def test_the_objects_a_run_shows_are_named() -> None:
    """In words (:func:`scene_of`) and as the gate compares them (:func:`scene_id`): the split, the
    test split for a summary that recorded no configuration, or the asset directory."""
    instances = {0: "laptop/test/3"}
    train = _scene_run("dicart", instances, split="train")
    assert scene_of(train) == scene_id(train) == "split train"
    unrecorded = _run("oracle", {0: (True, 0.01)})
    assert config_of(unrecorded) == {}
    assert scene_of(unrecorded) == scene_id(unrecorded) == "split test"
    assert scene_of(_scene_run("dicart", instances, asset="/data/laptops")) == "asset /data/laptops"


def test_the_objects_line_is_a_paragraph_of_its_own() -> None:
    """A blank line ends the table before the objects are named: a line right below a markdown
    table would render as one of its rows."""
    a = _scene_run("dicart", {0: "laptop/test/3", 1: "laptop/test/7"})
    b = _scene_run("dicart", {0: "laptop/test/3", 1: "laptop/test/7"}, depth_noise="realistic")
    md = to_markdown(compare_runs([a, b]))
    assert md.endswith(
        "| OpenLaptop-v2 | dicart | dicart | 2 | 1.000 | 1.000 | +0.000 | 0 | 0 | 1 | n/a | n/a |\n"
        "\n"
        "Objects: split test.\n"
        "- dicart and dicart differ in depth_noise: 'none' against 'realistic'\n"
    )
