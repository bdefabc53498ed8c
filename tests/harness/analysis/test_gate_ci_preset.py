"""The regression gate end to end: a fresh CI-preset run on the simulator still passes the
baselines committed in tests/baselines, and fails doctored ones with exit 1."""

import json
from pathlib import Path

import pytest

from harness.analysis.gate import Baseline, GateError, check
from harness.cli import main
from harness.eval.config import PRESETS, EvalConfig
from harness.eval.rundir import load_run
from harness.eval.runner import run_eval

pytestmark = pytest.mark.sim

BASELINES = Path(__file__).parents[2] / "baselines"


@pytest.fixture(scope="module")
def ci_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = {}
    for spec in ("oracle", "noisy-oracle:trans_m=0.1"):
        d = tmp_path_factory.mktemp("ci") / spec.replace(":", "_").replace("=", "_")
        run_eval(EvalConfig("OpenDrawer-v2", spec, **PRESETS["ci"]), d)
        out[spec] = d
    return out


def test_gate_passes_the_committed_baselines(ci_runs: dict[str, Path]) -> None:
    for spec, d in ci_runs.items():
        name = spec.replace(":", "_").replace("=", "_")
        assert main(["check", str(d), "--baseline", str(BASELINES / f"ci-OpenDrawer-v2-{name}.json")]) == 0


def test_gate_fails_doctored_baselines(
    ci_runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = json.loads((BASELINES / "ci-OpenDrawer-v2-noisy-oracle_trans_m_0.1.json").read_text())
    better = dict(base, success_rate=1.0, successes=100, episodes=100)
    better["median_target_errors"] = dict(base["median_target_errors"], translation_error_m=0.01)
    path = tmp_path / "doctored.json"
    path.write_text(json.dumps(better))
    assert main(["check", str(ci_runs["noisy-oracle:trans_m=0.1"]), "--baseline", str(path)]) == 1
    out = capsys.readouterr().out
    assert "REGRESSION success_rate" in out and "REGRESSION median translation_error_m" in out
    # a baseline only slightly better than the run is within sampling noise
    close = Baseline.from_dict(dict(base, success_rate=min(1.0, base["success_rate"] + 0.1)))
    assert check(load_run(ci_runs["noisy-oracle:trans_m=0.1"]), close) == []
    with pytest.raises(GateError, match="baseline is for estimator"):
        check(load_run(ci_runs["oracle"]), Baseline.from_dict(base))
