"""A collection of user objects in a task: each episode's object comes from its seed, on a new
seed stream, so that its episode is exactly the one its object alone would give; the dataset's
dev laptops as one collection (skipped when they are absent)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from tasks.assets.partnet import import_asset
from tasks.open_laptop import OpenLaptopEnv
from tasks.placement import episode_object
from tests.tasks.assets.partnet_fixture import DEV_ASSETS, dev_objects, link_copy, write_laptop
from tests.tasks.user_asset import write_asset

pytestmark = [pytest.mark.sim, pytest.mark.filterwarnings("ignore")]
TASK = OpenLaptopEnv.category.task_id  # importing the class registers the task
NAMES = ("lap_a", "notebook", "lap_c")  # sorted: lap_a, lap_c, notebook


@pytest.fixture(autouse=True)
def _cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APELOOP_CACHE", str(tmp_path / "cache"))


def _collection(root: Path) -> Path:
    import_asset(write_laptop(root / "lap_a"))  # a scale range, drawn per episode
    import_asset(write_laptop(root / "lap_c", upper=0.9))
    write_asset(root / "notebook")  # one fixed scale
    return root


def _episode(env: Any, seed: int) -> dict[str, Any]:
    env.reset(seed=seed)
    task = env.unwrapped
    gt = task.ground_truth()
    return {
        "instance": task.instance_id,
        "scale": task.asset.scale,
        "target": task.target_part,
        "poses": np.stack([p.pose for p in gt.parts]),
        "extents": np.stack([p.extents for p in gt.parts]),
        "states": task.joint_states(),
        "camera": task.observe(rng=np.random.default_rng(0)).extrinsics,
    }


def _same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert (a["instance"], a["scale"], a["target"]) == (b["instance"], b["scale"], b["target"])
    for key in ("poses", "extents", "states", "camera"):
        np.testing.assert_allclose(a[key], b[key], atol=1e-9, err_msg=key)


def test_each_episode_draws_its_object_from_its_seed_and_reproduces(tmp_path: Path) -> None:
    root = _collection(tmp_path / "set")
    env = gym.make(TASK, obs_mode="none", asset=str(root))
    task: Any = env.unwrapped
    assert task.reconfiguration_freq == 1  # a new object (or scale) each episode: rebuilt each reset
    names = sorted(NAMES)
    seeds = list(range(9))
    episodes = {s: _episode(env, s) for s in seeds}
    for s, ep in episodes.items():
        assert ep["instance"] == f"urdf/{names[episode_object(s, len(names))]}", s
    assert {ep["instance"] for ep in episodes.values()} == {f"urdf/{n}" for n in names}
    for s in (seeds[0], seeds[3], seeds[2]):  # again, out of order: the same episode
        _same(_episode(env, s), episodes[s])
    env.close()


def test_an_episode_of_a_collection_is_the_episode_of_its_object_alone(tmp_path: Path) -> None:
    root = _collection(tmp_path / "set")
    names = sorted(NAMES)
    env = gym.make(TASK, obs_mode="none", asset=str(root))
    by_object: dict[str, int] = {}
    for s in range(12):  # one seed per object
        by_object.setdefault(names[episode_object(s, len(names))], s)
    for name, seed in sorted(by_object.items()):
        alone = gym.make(TASK, obs_mode="none", asset=str(root / name))
        _same(_episode(env, seed), _episode(alone, seed))  # scale, pose, states, target, camera
        alone.close()
    env.close()


@pytest.mark.skipif(not DEV_ASSETS.is_dir(), reason=f"no dev objects in {DEV_ASSETS}")
def test_the_dev_laptops_as_one_collection(tmp_path: Path) -> None:
    laptops = dev_objects("Laptop")
    assert len(laptops) >= 2
    root = tmp_path / "laptops"
    for source in laptops:
        import_asset(link_copy(source, root / source.name))
    env = gym.make(TASK, obs_mode="none", asset=str(root))
    OpenLaptopEnv.check_asset(root)
    seen = set()
    for seed in range(3 * len(laptops)):
        env.reset(seed=seed)
        task: Any = env.unwrapped
        seen.add(task.instance_id)
        assert task.instance_id == f"urdf/{laptops[episode_object(seed, len(laptops))].name}"
        gt = task.ground_truth()
        lift = gt.parts[0].pose[2, 3] - gt.parts[0].extents[2]  # on the table, or on a part that hangs lower
        assert -1e-3 <= lift <= 0.01, (task.instance_id, lift)
    assert seen == {f"urdf/{p.name}" for p in laptops}
    env.close()


def test_a_run_over_a_collection_resumes_and_reports_per_object(tmp_path: Path) -> None:
    from harness.cli import main
    from harness.eval.config import EvalConfig, episode_seeds
    from harness.eval.rundir import load_run
    from harness.eval.runner import run_eval

    root = tmp_path / "set"
    write_asset(root / "a")
    write_asset(root / "b")
    out = tmp_path / "run"
    config = EvalConfig(TASK, "oracle", episodes=3, seed=5, asset=str(root))
    run_eval(config, out)
    first = (out / "episodes.jsonl").read_text()
    run_eval(EvalConfig(TASK, "oracle", episodes=6, seed=5, asset=str(root)), out)  # resumes: same config
    assert (out / "episodes.jsonl").read_text().startswith(first)
    run = load_run(out)
    seeds = episode_seeds(5, 6)
    assert [r.seed for r in run.records] == seeds
    assert [r.instance for r in run.records] == [f"urdf/{'ab'[episode_object(s, 2)]}" for s in seeds]
    assert {r.instance for r in run.records} == {"urdf/a", "urdf/b"}
    assert main(["report", str(out), "--out", str(tmp_path / "report")]) == 0
    text = (tmp_path / "report" / "report.md").read_text()
    section = text.split("## Success per object", 1)[1].split("\n## ", 1)[0]
    for name in ("a", "b"):
        n = sum(r.instance == f"urdf/{name}" for r in run.records)
        assert f"| {TASK} | oracle (asset set) | urdf/{name} | {n} |" in section
