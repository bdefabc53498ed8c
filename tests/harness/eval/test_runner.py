"""One episode and a run directory, on the simulator: reproducibility, recorded failures, resume."""

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.contract import ESTIMATORS, ArticulationEstimate, Estimator, Observation
from harness.eval.config import EvalConfig, RunError, episode_seeds
from harness.eval.episode import run_episode
from harness.eval.factory import make_estimator, make_policy, make_task_env
from harness.eval.records import EpisodeRecord
from harness.eval.runner import run_eval

pytestmark = pytest.mark.sim


class Raising(Estimator):
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        raise RuntimeError("model exploded")


class NaNs(Estimator):
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        d = make_estimator("dummy").estimate(obs).to_dict()
        d["parts"][0]["pose"][0][3] = float("nan")
        return ArticulationEstimate.from_dict(d)


class Spy(Estimator):
    """Not privileged: the runner must never open the ground-truth channel for it."""

    received = False

    def receive_ground_truth(self, ground_truth: ArticulationEstimate) -> None:
        Spy.received = True

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        return make_estimator("dummy").estimate(obs)


@pytest.fixture(scope="module", autouse=True)
def _test_estimators() -> Iterator[None]:
    """This module's estimators exist only while its tests run."""
    with ESTIMATORS.registered("test-raising", Raising), ESTIMATORS.registered("test-nans", NaNs):
        with ESTIMATORS.registered("test-spy", Spy):
            yield


@pytest.fixture(scope="module")
def drawer_env() -> Any:
    env = make_task_env(EvalConfig("OpenDrawer-v2", "oracle"))
    yield env
    env.close()


def _strip(record: EpisodeRecord) -> dict[str, Any]:
    return {k: v for k, v in record.to_dict().items() if k != "timing"}


def test_a_seeded_episode_reproduces_its_record(drawer_env: Any) -> None:
    config = EvalConfig("OpenDrawer-v2", "oracle")
    policy = make_policy("grasp-pull")
    a = run_episode(drawer_env, make_estimator("oracle"), policy, 5, config)
    run_episode(drawer_env, make_estimator("oracle"), policy, 6, config)
    b = run_episode(drawer_env, make_estimator("oracle"), policy, 5, config)
    assert _strip(a) == _strip(b)
    assert a.success and a.failure is None
    assert a.errors is not None and a.errors.parts["body"].rotation_error_deg == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("spec, fragment", [("test-raising", "model exploded"), ("test-nans", "NaN")])
def test_estimator_failures_are_recorded_not_fatal(drawer_env: Any, spec: str, fragment: str) -> None:
    record = run_episode(
        drawer_env, make_estimator(spec), make_policy("grasp-pull"), 3, EvalConfig("OpenDrawer-v2", spec)
    )
    assert record.failure == "estimator_failure" and not record.success
    assert record.error is not None and fragment in record.error


def test_non_privileged_estimators_never_see_ground_truth(drawer_env: Any) -> None:
    Spy.received = False
    record = run_episode(
        drawer_env, make_estimator("test-spy"), make_policy("grasp-pull"), 4, EvalConfig("OpenDrawer-v2", "test-spy")
    )
    assert not Spy.received
    assert not record.success


def test_resume_skips_recorded_episodes_and_drops_a_torn_line(tmp_path: Path) -> None:
    out = tmp_path / "run"
    run_eval(EvalConfig("OpenLaptop-v2", "oracle", episodes=2, seed=1), out)
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(x)["seed"] for x in lines] == episode_seeds(1, 2)
    with (out / "episodes.jsonl").open("a") as fh:
        fh.write('{"seed": 12, "succ')  # a run killed mid-write
    summary = run_eval(EvalConfig("OpenLaptop-v2", "oracle", episodes=3, seed=1), out)
    seeds = [json.loads(x)["seed"] for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert seeds == episode_seeds(1, 3)
    assert summary.episodes == 3 and summary.success_ci95[0] <= summary.success_rate <= summary.success_ci95[1]
    assert summary.provenance["seeds"] == episode_seeds(1, 3)
    for key in ("rotation_error_deg", "translation_error_m", "axis_angle_error_deg", "axis_distance_error_m"):
        assert summary.metrics[key].n + summary.metrics[key].failed > 0
    with pytest.raises(RunError, match=r"another run \(changed: task 'OpenLaptop-v2' -> 'OpenDrawer-v2'\)"):
        run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=1, seed=1), out)


def test_bad_run_inputs_fail_clearly(tmp_path: Path) -> None:
    with pytest.raises(RunError, match="did you mean 'OpenDrawer-v2'"):
        EvalConfig("OpenDrawr-v1", "oracle")
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(RunError, match="cannot write"):
        run_eval(EvalConfig("OpenDrawer-v2", "oracle", episodes=1), blocker / "sub")
    assert episode_seeds(0, 5) == episode_seeds(0, 8)[:5]  # prefix-stable: a longer run extends a shorter one
    with pytest.raises(RunError, match="unknown viewpoint 'above'; choose one of \\['rig', 'wide'\\]"):
        EvalConfig("OpenDrawer-v2", "oracle", viewpoint="above")


def test_the_wide_viewpoint_reaches_the_task(tmp_path: Path) -> None:
    env = make_task_env(EvalConfig("OpenLaptop-v2", "oracle", viewpoint="wide"))
    try:
        assert env.unwrapped.viewpoint == "wide"
    finally:
        env.close()
    env = make_task_env(EvalConfig("OpenLaptop-v2", "oracle"))
    try:
        assert env.unwrapped.viewpoint == "rig"
    finally:
        env.close()


def test_a_killed_run_resumes_without_losing_or_duplicating(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "killed"
    args = [
        sys.executable,
        "-m",
        "harness.cli",
        "eval",
        "--task",
        "OpenLaptop-v2",
        "--estimator",
        "oracle",
        "--episodes",
        "8",
        "--seed",
        "3",
        "--out",
        str(out),
        "--quiet",
        "--workers",
        "0",
    ]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    episodes = out / "episodes.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if episodes.exists() and len(episodes.read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # mid-episode, as a crash or Ctrl-C would
    proc.wait()
    kept = [json.loads(x)["seed"] for x in episodes.read_text().splitlines() if x.strip().endswith("}")]
    assert 2 <= len(kept) < 8
    assert subprocess.run(args, capture_output=True, timeout=600).returncode == 0
    seeds = [json.loads(x)["seed"] for x in episodes.read_text().splitlines()]
    assert sorted(seeds) == sorted(episode_seeds(3, 8)) and len(seeds) == 8
    assert seeds[: len(kept)] == kept  # what was recorded before the kill is kept as it was


@pytest.mark.parametrize("fill, fragment", [(0.0, "not in view"), (float("nan"), "NaN")])
def test_empty_or_nan_depth_is_a_recorded_bad_observation(
    drawer_env: Any, fill: float, fragment: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import dataclasses

    base = drawer_env.unwrapped
    real = type(base).capture  # the episode observes what capture() rendered

    def broken(self: Any) -> Any:
        cap = real(self)
        return dataclasses.replace(cap, depth=np.full_like(cap.depth, fill))

    monkeypatch.setattr(type(base), "capture", broken)
    record = run_episode(
        drawer_env, make_estimator("oracle"), make_policy("grasp-pull"), 8, EvalConfig("OpenDrawer-v2", "oracle")
    )
    assert record.failure == "bad_observation" and record.error is not None and fragment in record.error
    assert not record.success


def test_a_run_refuses_to_resume_with_an_estimator_that_resolves_differently(tmp_path: Path) -> None:
    out = tmp_path / "run"
    config = EvalConfig("OpenLaptop-v2", "oracle", episodes=1, seed=3)
    run_eval(config, out)
    stored = json.loads((out / "estimator.json").read_text())
    (out / "estimator.json").write_text(json.dumps(stored | {"checkpoint_sha256": "drawer.pt=0123"}))  # retrained
    before = (out / "episodes.jsonl").read_text()
    with pytest.raises(RunError, match=r"another estimator.*checkpoint_sha256"):
        run_eval(EvalConfig("OpenLaptop-v2", "oracle", episodes=2, seed=3), out)
    assert (out / "episodes.jsonl").read_text() == before
    (out / "estimator.json").write_text(json.dumps(stored))
    assert run_eval(EvalConfig("OpenLaptop-v2", "oracle", episodes=2, seed=3), out).episodes == 2
