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
