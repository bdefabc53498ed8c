"""The regression gate on synthetic runs, each case designed from the rule:

- success fails when the baseline rate lies above the new run's Wilson 95 % upper bound;
- an error fails when the lower end of the new run's bootstrap 95 % interval of the median target
  error exceeds ``baseline * (1 + rel_tol) + abs_tol`` (rel_tol 0.1; abs_tol 0.5 deg, 0.005 m, 0.5 deg).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import pytest

from harness.analysis.gate import GATED_ERRORS, Baseline, GateError, Violation, check, make_baseline
from harness.cli import main
from harness.eval.config import EvalConfig
from harness.eval.jsonfiles import read_json
from harness.eval.records import EpisodeRecord, Run
from harness.eval.summary import summarize_run
from harness.metrics import ArticulationErrors, JointErrors, PartErrors, bootstrap_median_ci, wilson_interval

pytestmark = pytest.mark.unit

BASELINES = Path(__file__).parents[2] / "baselines"
TIMING = {"estimate_s": 0.1, "policy_s": 0.2, "sim_s": 0.3, "episode_s": 0.6}
KEYS = ("rotation_error_deg", "translation_error_m", "axis_angle_error_deg")
ARG = {"rotation_error_deg": "rot", "translation_error_m": "trans", "axis_angle_error_deg": "axis"}
"""The keyword of :func:`_run` that sets each gated metric."""


def _run(
    successes: list[bool],
    trans: list[float | None] | None = None,
    rot: list[float | None] | None = None,
    axis: list[float | None] | None = None,
    task: str = "OpenDrawer-v2",
    estimator: str = "oracle",
) -> Run:
    """A run whose episode i has the target-part errors trans[i], rot[i], axis[i] (None: no estimate)."""
    n = len(successes)
    trans = trans if trans is not None else [0.0] * n
    rot = rot if rot is not None else [0.0] * n
    axis = axis if axis is not None else [0.0] * n
    records = []
    for i in range(n):
        errors = None
        if trans[i] is not None:
            errors = ArticulationErrors(
                {"drawer_0": PartErrors(rot[i], trans[i])},  # type: ignore[arg-type]
                {"drawer_0": JointErrors(axis[i], None, 0.0)},  # type: ignore[arg-type]
            )
        failure = None if successes[i] else ("estimator_failure" if errors is None else "missed_handle")
        records.append(EpisodeRecord(i, successes[i], failure, None, TIMING, target_part="drawer_0", errors=errors))
    summary = summarize_run(records, EvalConfig(task, estimator, episodes=n), {"seeds": list(range(n))})
    return Run(Path("runs/synthetic"), summary, records)


def _baseline(success_rate: float = 0.0, **errors: float) -> Baseline:
    return Baseline("OpenDrawer-v2", "oracle", 10, round(10 * success_rate), success_rate, dict(errors))


def _metrics(violations: list[Violation]) -> list[str]:
    return [v.metric for v in violations]


# --- the baseline file ---------------------------------------------------------------------------


def test_the_committed_baselines_parse() -> None:
    files = sorted(BASELINES.glob("*.json"))
    assert files
    for path in files:
        b = Baseline.from_dict(read_json(path), str(path))
        assert b.task == "OpenDrawer-v2" and 0.0 <= b.success_rate <= 1.0
        assert set(b.median_target_errors) == set(GATED_ERRORS)


def _valid() -> dict[str, Any]:
    return {
        "task": "OpenDrawer-v2",
        "estimator": "oracle",
        "episodes": 6,
        "successes": 6,
        "success_rate": 1.0,
        "median_target_errors": {
            "rotation_error_deg": 0.01,
            "translation_error_m": 1e-8,
            "axis_angle_error_deg": math.inf,
        },
    }


def test_a_valid_baseline() -> None:
    b = Baseline.from_dict(_valid(), "b.json")
    assert b == Baseline("OpenDrawer-v2", "oracle", 6, 6, 1.0, _valid()["median_target_errors"])
    for rate in (0, 0.0, 1, 0.5):
        assert Baseline.from_dict({**_valid(), "success_rate": rate}).success_rate == rate
    assert isinstance(Baseline.from_dict({**_valid(), "success_rate": 1}).success_rate, float)


@pytest.mark.parametrize(
    "content, message",
    [
        ([], "a baseline is a JSON object, got list"),
        ("oracle", "a baseline is a JSON object, got str"),
        (None, "got NoneType"),
        ({**_valid(), "success_rate": "0.5"}, "success_rate must be a number in \\[0, 1\\], got '0.5'"),
        ({**_valid(), "success_rate": True}, "success_rate must be a number"),
        ({**_valid(), "success_rate": 1.01}, "success_rate must be a number"),
        ({**_valid(), "success_rate": -0.01}, "success_rate must be a number"),
        ({**_valid(), "success_rate": None}, "success_rate must be a number"),
        ({**_valid(), "median_target_errors": [0.1]}, "median_target_errors must map metric names to numbers"),
        ({**_valid(), "median_target_errors": {"translation_error_m": "0.1"}}, "median_target_errors must map"),
        ({**_valid(), "median_target_errors": {"translation_error_m": None}}, "median_target_errors must map"),
        ({**_valid(), "median_target_errors": {"translation_error_m": False}}, "median_target_errors must map"),
        ({k: v for k, v in _valid().items() if k != "successes"}, r"not an apeloop baseline \(lacks \['successes'\]"),
        (
            {k: v for k, v in _valid().items() if k not in ("task", "median_target_errors")},
            r"lacks \['task', 'median_target_errors'\]",
        ),
        ({}, "write one with apeloop check --write-baseline"),
    ],
)
def test_malformed_baselines_name_the_file(tmp_path: Path, content: Any, message: str) -> None:
    path = tmp_path / "my-baseline.json"
    path.write_text(json.dumps(content))
    with pytest.raises(GateError, match=message) as info:
        Baseline.from_dict(read_json(path), str(path))
    assert str(info.value).startswith(f"{path}: ")


def test_the_default_label_of_a_baseline() -> None:
    with pytest.raises(GateError, match=r"^baseline: a baseline is a JSON object"):
        Baseline.from_dict([])


def test_a_summary_is_not_a_baseline(tmp_path: Path) -> None:
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(_run([True, False]).summary.to_dict()))
    with pytest.raises(GateError, match=rf"{path}: not an apeloop baseline \(lacks \['median_target_errors'\]"):
        Baseline.from_dict(read_json(path), str(path))


# --- success rate against the Wilson upper bound -------------------------------------------------


def test_success_is_judged_against_the_wilson_upper_bound() -> None:
    run = _run([True] * 5 + [False] * 5)
    lo, hi = wilson_interval(5, 10)
    assert check(run, _baseline(hi)) == []  # at the bound: passes (strictly above fails)
    assert check(run, _baseline(0.5)) == [] and check(run, _baseline(0.0)) == []
    assert check(run, _baseline(lo + 0.05)) == []  # above the lower bound is no regression
    (v,) = check(run, _baseline(hi + 1e-9))
    assert v == Violation("success_rate", hi + 1e-9, 0.5, hi)
    assert _metrics(check(run, _baseline(0.8))) == ["success_rate"]


def test_success_bounds_at_the_ends() -> None:
    assert check(_run([True] * 10), _baseline(1.0)) == []  # upper bound exactly 1
    none = _run([False] * 10)
    hi = wilson_interval(0, 10)[1]
    assert check(none, _baseline(hi)) == []
    (v,) = check(none, _baseline(0.3))
    assert (v.metric, v.current, v.bound) == ("success_rate", 0.0, hi)


def test_a_baseline_slightly_better_than_the_run_is_within_sampling_noise() -> None:
    run = _run([True, False, True, False, True, False])
    assert check(run, _baseline(0.5 + 0.1)) == []
    assert _metrics(check(run, _baseline(1.0))) == ["success_rate"]


# --- errors: the lower end of the bootstrap interval of the median -----------------------------------


def test_errors_are_judged_by_the_lower_end_of_the_bootstrap_interval() -> None:
    """Half the episodes at 0.02 m, half at 0.10 m: the median (0.06) and the upper end (0.10) lie
    above the bound, the lower end (0.02) below it, so the gate passes."""
    trans = [0.02, 0.10] * 10
    run = _run([True] * 20, trans=trans)
    base = 0.0409
    bound = base * 1.1 + 0.005
    lo, hi = bootstrap_median_ci(trans)
    assert lo < bound < 0.06 < hi  # the case separates the three
    assert check(run, _baseline(translation_error_m=base)) == []
    # a run whose whole interval lies above the bound fails, naming the median
    worse = _run([True] * 20, trans=[0.06] * 20)
    (v,) = check(worse, _baseline(translation_error_m=base))
    assert v.metric == "median translation_error_m"
    assert (v.baseline, v.current, v.bound) == (base, pytest.approx(0.06), pytest.approx(bound))


def test_an_error_at_the_bound_passes() -> None:
    """The lower end must *exceed* the bound: 0.005 m from a zero baseline is exactly the bound."""
    assert 0.0 * (1 + 0.10) + 0.005 == 0.005
    assert check(_run([True] * 6, trans=[0.005] * 6), _baseline(translation_error_m=0.0)) == []
    assert _metrics(check(_run([True] * 6, trans=[0.00501] * 6), _baseline(translation_error_m=0.0))) == [
        "median translation_error_m"
    ]


def test_the_relative_tolerance_defaults_to_ten_percent() -> None:
    """Baseline 0.1 m: the bound is 0.1 * 1.1 + 0.005 = 0.115 m at the default."""
    inside = _run([True] * 6, trans=[0.1149] * 6)
    outside = _run([True] * 6, trans=[0.1151] * 6)
    b = _baseline(translation_error_m=0.1)
    assert check(inside, b) == []
    assert _metrics(check(inside, b, rel_tol=0.09)) == ["median translation_error_m"]
    assert _metrics(check(outside, b)) == ["median translation_error_m"]
    assert check(outside, b, rel_tol=0.11) == []
    assert check(outside, b, rel_tol=0.10) == check(outside, b)


@pytest.mark.parametrize(
    "key, abs_tol",
    [("rotation_error_deg", 0.5), ("translation_error_m", 0.005), ("axis_angle_error_deg", 0.5)],
)
def test_the_absolute_tolerances(key: str, abs_tol: float) -> None:
    """From a zero baseline only the absolute tolerance is left: just below passes, just above fails,
    and a tolerance three times wider would pass what must fail."""
    assert GATED_ERRORS[key] == abs_tol
    b = _baseline(**{key: 0.0})
    for factor, fails in ((0.98, False), (1.02, True), (2.0, True), (2.9, True)):
        values = [abs_tol * factor] * 6
        run = _run([True] * 6, **{ARG[key]: values})
        assert _metrics(check(run, b)) == ([f"median {key}"] if fails else []), factor
    # with a baseline: 0.1 * 1.1 + abs_tol
    b = _baseline(**{key: 0.1})
    kw = ARG[key]
    assert check(_run([True] * 6, **{kw: [0.11 + abs_tol * 0.98] * 6}), b) == []
    assert _metrics(check(_run([True] * 6, **{kw: [0.11 + abs_tol * 1.2] * 6}), b)) == [f"median {key}"]


def test_each_metric_is_gated_on_its_own() -> None:
    run = _run([True] * 6, trans=[0.5] * 6, rot=[0.1] * 6, axis=[30.0] * 6)
    b = _baseline(rotation_error_deg=0.1, translation_error_m=0.01, axis_angle_error_deg=1.0)
    assert _metrics(check(run, b)) == ["median translation_error_m", "median axis_angle_error_deg"]
    both = check(_run([False] * 6, trans=[0.5] * 6), _baseline(1.0, translation_error_m=0.01))
    assert _metrics(both) == ["success_rate", "median translation_error_m"]


def test_metrics_the_baseline_lacks_or_cannot_bound_are_skipped() -> None:
    run = _run([True] * 6, trans=[9.0] * 6, rot=[90.0] * 6, axis=[90.0] * 6)
    assert check(run, _baseline()) == []
    assert check(run, _baseline(translation_error_m=math.inf, rotation_error_deg=math.nan)) == []
    assert _metrics(check(run, _baseline(translation_error_m=math.inf, rotation_error_deg=1.0))) == [
        "median rotation_error_deg"
    ]


def test_failed_estimates_count_against_the_run() -> None:
    """Failed estimates are +inf target errors, not dropped: 4 episodes at 0.01 m, 10 at 0.10 m
    and 6 failed put the lower end at 0.10 m (above the 0.06 m bound); without the failures it
    would be 0.055 m (below)."""
    trans: list[float | None] = [0.01] * 4 + [0.10] * 10 + [None] * 6
    run = _run([True] * 20, trans=trans)
    b = _baseline(translation_error_m=0.05)
    assert bootstrap_median_ci([t for t in trans if t is not None])[0] < 0.05 * 1.1 + 0.005
    (v,) = check(run, b)
    assert v.metric == "median translation_error_m" and v.current == pytest.approx(0.10)


@pytest.mark.parametrize("failed", [6, 5])
def test_a_run_without_estimates_fails_the_error_gate(failed: int) -> None:
    """With (nearly) every estimate failed, the lower end is +inf, which exceeds any bound (it was
    nan, and `nan > bound` is False: the gate passed such a run; a bug found here and fixed)."""
    trans: list[float | None] = [0.001] * (6 - failed) + [None] * failed
    run = _run([True] * 6, trans=trans)
    assert "median translation_error_m" in _metrics(check(run, _baseline(1.0, translation_error_m=0.01)))


def test_a_baseline_of_another_task_or_estimator_is_refused() -> None:
    run = _run([True] * 3)
    with pytest.raises(GateError, match="baseline is for estimator 'noisy-oracle', the run is 'oracle'"):
        check(run, Baseline("OpenDrawer-v2", "noisy-oracle", 3, 3, 1.0, {}))
    with pytest.raises(ValueError, match="baseline is for task 'OpenLaptop-v2', the run is 'OpenDrawer-v2'"):
        check(run, Baseline("OpenLaptop-v2", "oracle", 3, 3, 1.0, {}))


def test_a_baseline_of_other_objects_is_refused(tmp_path: Path) -> None:
    run = _run([True] * 3)
    base = Baseline.from_dict(make_baseline(run))
    real = dataclasses.replace(
        run, summary=dataclasses.replace(run.summary, provenance={"config": {"asset": "/x/cabinets"}})
    )
    with pytest.raises(
        GateError, match=r"baseline is for other objects \(split test\), the run shows asset /x/cabinets"
    ):
        check(real, base)
    (tmp_path / "asset.json").write_text(json.dumps({"sha256": "abc", "objects": ["a"]}))
    here = dataclasses.replace(real, path=tmp_path)
    assert Baseline.from_dict(make_baseline(here)).objects == "objects abc"  # the objects, wherever they lie
    assert check(here, Baseline.from_dict(make_baseline(here))) == []
    assert check(real, dataclasses.replace(base, objects=None)) == []  # a baseline from before: not checked
    with pytest.raises(GateError, match="objects must be a string"):
        Baseline.from_dict({**make_baseline(run), "objects": 3})


def test_a_baseline_of_other_sensing_is_refused() -> None:
    clean = _run([True] * 3)
    config = {"depth_noise": "none", "viewpoint": "rig", "n_points": 1024, "policy": "grasp-pull"}
    clean = dataclasses.replace(clean, summary=dataclasses.replace(clean.summary, provenance={"config": config}))
    base = Baseline.from_dict(make_baseline(clean))
    assert base.sensing == config and check(clean, base) == []
    noisy_config = {**config, "depth_noise": "realistic"}
    noisy = dataclasses.replace(clean, summary=dataclasses.replace(clean.summary, provenance={"config": noisy_config}))
    with pytest.raises(GateError, match="other sensing \\(depth_noise 'none' -> 'realistic'\\)"):
        check(noisy, base)
    with pytest.raises(GateError, match="sensing must be an object"):
        Baseline.from_dict({**make_baseline(clean), "sensing": "clean"})


# --- writing a baseline, and the command line -------------------------------------------------------


def test_make_baseline_describes_the_run_and_the_run_passes_it() -> None:
    run = _run(
        [True, True, False, True], trans=[0.01, 0.03, None, 0.02], rot=[1.0, 2.0, None, 3.0], axis=[0.5, 0.1, None, 0.2]
    )
    b = make_baseline(run)
    assert b == {
        "task": "OpenDrawer-v2",
        "estimator": "oracle",
        "episodes": 4,
        "successes": 3,
        "success_rate": 0.75,
        "median_target_errors": {"rotation_error_deg": 2.5, "translation_error_m": 0.025, "axis_angle_error_deg": 0.35},
        "objects": "split test",
        "sensing": {"depth_noise": None, "viewpoint": None, "n_points": None, "policy": None},
    }
    assert b["median_target_errors"] == {k: run.median_target_error(k) for k in KEYS}
    assert check(run, Baseline.from_dict(json.loads(json.dumps(b)))) == []
    failed = _run([False] * 3, trans=[None] * 3)
    assert make_baseline(failed)["median_target_errors"]["translation_error_m"] == math.inf
    assert check(failed, Baseline.from_dict(make_baseline(failed))) == []


def test_violation_message() -> None:
    v = Violation("median translation_error_m", 0.1, 0.2, 0.115)
    assert str(v) == "median translation_error_m: baseline 0.1, now 0.2 (allowed 0.115; off by 0.085)"


def _results_dir(d: Path, run: Run) -> Path:
    d.mkdir(parents=True)
    (d / "summary.json").write_text(json.dumps(run.summary.to_dict()))
    (d / "episodes.jsonl").write_text("".join(json.dumps(r.to_dict()) + "\n" for r in run.records))
    return d


def test_the_check_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _run([True, False, True, False, True, False], trans=[0.03] * 6)
    d = _results_dir(tmp_path / "run", run)
    base = tmp_path / "baseline.json"
    assert main(["check", str(d), "--baseline", str(base), "--write-baseline"]) == 0
    assert json.loads(base.read_text()) == json.loads(json.dumps(make_baseline(run)))
    assert main(["check", str(d), "--baseline", str(base)]) == 0
    assert "ok: OpenDrawer-v2 / oracle within the baseline's tolerances (3/6 opened)" in capsys.readouterr().out
    better = dict(json.loads(base.read_text()), success_rate=1.0, successes=100, episodes=100)
    better["median_target_errors"] = dict(better["median_target_errors"], translation_error_m=0.01)
    doctored = tmp_path / "doctored.json"
    doctored.write_text(json.dumps(better))
    assert main(["check", str(d), "--baseline", str(doctored)]) == 1
    out = capsys.readouterr().out
    assert "REGRESSION success_rate" in out and "REGRESSION median translation_error_m" in out
    # a generous relative tolerance lets the errors through, not the success rate
    assert main(["check", str(d), "--baseline", str(doctored), "--rel-tol", "3"]) == 1
    out = capsys.readouterr().out
    assert "REGRESSION success_rate" in out and "translation_error_m" not in out
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    assert main(["check", str(d), "--baseline", str(bad)]) == 2
    assert f"{bad}: a baseline is a JSON object" in capsys.readouterr().err


def test_the_refusals_of_other_objects_or_sensing_say_what_to_do() -> None:
    """Each refusal names the baseline's setting and the run's, every changed sensing key among
    them, and tells the user to write a baseline from a run of this setting."""
    run = _run([True] * 3)
    real = dataclasses.replace(
        run, summary=dataclasses.replace(run.summary, provenance={"config": {"asset": "/x/cabinets"}})
    )
    with pytest.raises(GateError) as exc:
        check(real, Baseline.from_dict(make_baseline(run)))
    assert str(exc.value) == (
        "baseline is for other objects (split test), the run shows asset /x/cabinets (asset /x/cabinets); "
        "write a baseline from a run on these objects"
    )
    config = {"depth_noise": "none", "viewpoint": "rig", "n_points": 1024, "policy": "grasp-pull"}
    clean = dataclasses.replace(run, summary=dataclasses.replace(run.summary, provenance={"config": config}))
    other = {**config, "depth_noise": "realistic", "n_points": 512}
    changed = dataclasses.replace(run, summary=dataclasses.replace(run.summary, provenance={"config": other}))
    with pytest.raises(GateError) as exc:
        check(changed, Baseline.from_dict(make_baseline(clean)))
    assert str(exc.value) == (
        "baseline was written under other sensing (depth_noise 'none' -> 'realistic', n_points 1024 -> 512); "
        "write a baseline from a run of this setting"
    )
