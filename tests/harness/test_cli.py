from pathlib import Path

import pytest

from harness.cli import main


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--task", "OpenDrwer-v1", "--estimator", "oracle"], "did you mean 'OpenDrawer-v1'"),
        (["--task", "OpenDrawer-v1", "--estimator", "orcale"], "did you mean 'oracle'"),
        (["--task", "OpenDrawer-v1", "--estimator", "oracle:x"], "malformed spec"),
    ],
)
def test_bad_command_lines_get_one_clear_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main(["eval", *argv, "--episodes", "1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()  # nothing created, nothing destroyed


def _eval_on_asset(asset: Path, out: Path) -> int:
    return main(
        [
            "eval",
            "--task",
            "OpenLaptop-v1",
            "--estimator",
            "oracle",
            "--asset",
            str(asset),
            "--episodes",
            "1",
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "0",
        ]
    )


def test_user_urdf_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from tests.tasks.test_urdf import _write_asset

    out = tmp_path / "run"
    assert _eval_on_asset(_write_asset(tmp_path / "notebook"), out) == 0
    record = json.loads((out / "episodes.jsonl").read_text())
    assert record["instance"] == "urdf/notebook" and record["failure"] != "estimator_failure"
    broken = _write_asset(tmp_path / "broken", mesh=False)
    capsys.readouterr()
    assert _eval_on_asset(broken, tmp_path / "run2") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lid.obj does not exist" in err[0]
    assert not (tmp_path / "run2").exists()
