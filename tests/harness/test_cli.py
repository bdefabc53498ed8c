"""The command line: one clear line and exit 2 for bad input, commands from every package."""

import json
from pathlib import Path

import pytest

from harness.cli import build_parser, main


@pytest.mark.unit
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--task", "OpenDrwer-v1", "--estimator", "oracle"], "did you mean 'OpenDrawer-v2'"),
        (["--task", "OpenDrawer-v2", "--estimator", "orcale"], "did you mean 'oracle'"),
        (["--task", "OpenDrawer-v2", "--estimator", "oracle:x"], "malformed spec"),
        (["--task", "OpenDrawer-v2", "--estimator", "noisy-oracle:rot_deg=true"], "must be a number, got True"),
        (["--task", "OpenDrawer-v2", "--estimator", "noisy-oracle:rot_deg=inf"], "finite number"),
        (["--task", "OpenDrawer-v2", "--estimator", "dicart:step=10"], "has no option 'step' (did you mean 'steps'?)"),
        (["--task", "OpenDrawer-v2", "--estimator", "oracle", "--policy", "grasp-pul"], "did you mean 'grasp-pull'"),
        (
            ["--task", "OpenDrawer-v2", "--estimator", "oracle", "--policy", "grasp-pull:nope=1"],
            "'grasp-pull' has no option 'nope'; its options: pregrasp_distance",
        ),
        (["--task", "OpenDrawer-v2", "--estimator", "oracle", "--workers", "-1"], "workers must be >= 0"),
        (
            ["--task", "OpenDrawer-v2", "--estimator", "oracle", "--policy", "grasp-pull:look_for_handle=maybe"],
            "option 'look_for_handle' must be true or false, got 'maybe'",
        ),
        (
            ["--task", "OpenDrawer-v2", "--estimator", "oracle", "--split", "tset"],
            "unknown split 'tset'; choose one of",
        ),
        (["--task", "OpenDrawer-v2", "--estimator", "oracle", "--depth-noise", "heavy"], "'heavy'"),
        (["--task", "OpenDrawer-v2", "--estimator", "oracle", "--split", "train", "--asset", "x"], "leave --split out"),
        (["--task", "OpenDrawer-v2", "--estimator", "oracle", "--episodes", "1000000000"], "episodes must lie in"),
    ],
)
def test_bad_command_lines_get_one_clear_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    if "--episodes" not in argv:
        argv = [*argv, "--episodes", "1"]
    assert main(["eval", *argv, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()  # nothing created, nothing destroyed


@pytest.mark.sim
def test_a_run_refused_after_its_estimator_started_still_prints_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without --quiet: no progress bar is drawn before the checks pass."""
    out = tmp_path / "out"
    argv = ["eval", "--task", "OpenDrawer-v2", "--estimator", "dicart:step=10", "--episodes", "1", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no option 'step' (did you mean 'steps'?)" in err[0] and "ep/s" not in err[0]
    assert not out.exists()


def _eval_on_asset(asset: Path, out: Path, episodes: int = 1) -> int:
    return main(
        [
            "eval",
            "--task",
            "OpenLaptop-v2",
            "--estimator",
            "oracle",
            "--asset",
            str(asset),
            "--episodes",
            str(episodes),
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "0",
        ]
    )


@pytest.mark.sim
def test_user_urdf_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tests.tasks.user_asset import write_asset

    out = tmp_path / "run"
    assert _eval_on_asset(write_asset(tmp_path / "notebook"), out) == 0
    record = json.loads((out / "episodes.jsonl").read_text())
    assert record["instance"] == "urdf/notebook" and record["failure"] != "estimator_failure"
    assert json.loads((out / "asset.json").read_text())["objects"] == ["."]  # what a resume checks
    (tmp_path / "notebook").rename(tmp_path / "moved")  # the same object elsewhere: the run resumes
    assert _eval_on_asset(tmp_path / "moved", out, episodes=2) == 0
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 2
    assert json.loads((out / "config.json").read_text())["asset"] == str(tmp_path / "moved")
    broken = write_asset(tmp_path / "broken", mesh=False)
    capsys.readouterr()
    assert _eval_on_asset(broken, tmp_path / "run2") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lid.obj does not exist" in err[0]
    assert not (tmp_path / "run2").exists()


@pytest.mark.unit
def test_every_package_adds_its_commands() -> None:
    parser = build_parser()
    commands = set(parser._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    assert {"eval", "report", "compare", "sweep", "check", "demo", "bench-tasks", "gen-data", "train"} <= commands
    assert {"bench-dicart", "accuracy"} <= commands


@pytest.mark.unit
@pytest.mark.parametrize(
    "content, fragment",
    [("[]", "JSON object"), ('{"task": 1}', "lacks"), ("{", "not valid JSON"), ("", "not valid JSON")],
)
def test_a_malformed_baseline_is_exit_2_naming_the_file(
    content: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    src = Path(__file__).parents[1] / "baselines" / "ci-OpenDrawer-v2-oracle.json"
    baseline = json.loads(src.read_text())
    summary = {
        "task": baseline["task"], "estimator": baseline["estimator"], "episodes": 1, "successes": 1,
        "success_rate": 1.0, "success_ci95": [0.2, 1.0], "failures": {}, "estimator_failures": 0,
        "metrics": {"all_parts_5deg_5cm": 1.0}, "per_part": {}, "per_joint": {}, "timing": {}, "provenance": {},
    }  # fmt: skip
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "episodes.jsonl").write_text("")
    bad = tmp_path / "baseline.json"
    bad.write_text(content)
    assert main(["check", str(run), "--baseline", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0] and str(bad) in err[0]


@pytest.mark.sim
@pytest.mark.parametrize(
    "option, fragment",
    [
        ("checkpoint=/nonexistent.pt", "does not exist"),
        ("checkpoint=CORRUPT", "not a usable DICArt checkpoint"),
        ("checkpoint=LAPTOP", "is a 'laptop' model, not a 'drawer' one"),
        ("hypotheses=100000", "hypotheses must be <= 64"),
    ],
)
def test_a_checkpoint_or_option_that_would_fail_every_episode_fails_before_any_output(
    option: str, fragment: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    laptop = Path(__file__).parents[2] / "dicart" / "checkpoints" / "laptop.pt"
    option = option.replace("CORRUPT", str(corrupt)).replace("LAPTOP", str(laptop))
    out = tmp_path / "out"
    argv = ["eval", "--task", "OpenDrawer-v2", "--estimator", f"dicart:{option}", "--episodes", "2", "--out", str(out)]
    assert main([*argv, "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]
    assert not out.exists()
