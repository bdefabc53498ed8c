"""The episode runner behind ``apeloop eval``: estimate, plan, act, score, record.

One episode: reset the task with its seed, render depth, build the estimator's
:class:`~harness.contract.Observation`, estimate (camera frame), map to the world frame, plan
with the grasp-and-pull policy, play the plan in the simulator, then record success, failure
class, errors against ground truth, visible ratios, timings and the estimate itself.

Files in the output directory:

- ``config.json``: the resolved run configuration (a rerun must match it to resume).
- ``estimator.json``: the estimator's resolved options (model weights' hashes included); a rerun
  whose estimator resolves differently (say, a retrained checkpoint) refuses to resume.
- ``episodes.jsonl``: one JSON record per episode, appended and flushed as each finishes.
  Rerunning with the same directory skips the seeds already recorded.
- ``summary.json``: aggregates (see :func:`summarize_run`), rewritten at the end of a run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from harness.contract import ArticulationEstimate, ContractError, Goal, Observation
from harness.estimator import Estimator, estimator_config, is_privileged, make_estimator
from harness.geometry import invert_pose, pose_from_wxyz
from harness.metrics import articulation_errors, summarize, wilson_interval

SCHEMA_VERSION = 1
TASK_CATEGORY = {"OpenDrawer-v1": "drawer", "OpenLaptop-v1": "laptop"}


class RunError(RuntimeError):
    """A run cannot start or resume (bad output directory, mismatched configuration...)."""


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """A closed-loop evaluation.

    Attributes:
        task: Task id (``OpenDrawer-v1`` or ``OpenLaptop-v1``).
        estimator: Estimator spec string, ``NAME[:key=value,...]``.
        episodes: Number of episodes.
        seed: Run seed; episode ``i`` uses :func:`episode_seeds`.
        split: Instance split to evaluate on (held-out ``test`` by default).
        depth_noise: Depth-noise preset.
        n_points: Points in the observation's point cloud.
        asset: A user URDF directory (PartNet-Mobility layout with ``apeloop.json``) to
            evaluate on instead of the procedural instances.
    """

    task: str
    estimator: str
    episodes: int = 100
    seed: int = 0
    split: str = "test"
    depth_noise: str = "none"
    n_points: int = 1024
    asset: str | None = None

    def __post_init__(self) -> None:
        if self.task not in TASK_CATEGORY:
            import difflib

            close = difflib.get_close_matches(self.task, TASK_CATEGORY, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise RunError(f"unknown task {self.task!r}{hint} Choose one of {sorted(TASK_CATEGORY)}")
        if self.episodes < 1:
            raise RunError(f"episodes must be >= 1, got {self.episodes}")


PRESETS: dict[str, dict[str, int]] = {
    # A few fixed seeds for CI regression runs: about ten seconds a task on a laptop CPU.
    "ci": {"episodes": 6, "seed": 0},
    # The numbers the project reports.
    "full": {"episodes": 100, "seed": 0},
}


def episode_seeds(seed: int, n: int) -> list[int]:
    """Seeds of a run's episodes: ``(seed * 1_000_003 + i) mod 2**31``; prefix-stable in ``n``."""
    return [(seed * 1_000_003 + i) % 2**31 for i in range(n)]


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.floating | float):
        f = float(x)
        return f if math.isfinite(f) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def make_task_env(config: EvalConfig) -> Any:
    """The task environment the runner drives (CPU, absolute joint targets, render on demand)."""
    import tasks  # noqa: F401  (registers the tasks)

    kwargs: dict[str, Any] = {"split": config.split, "depth_noise": config.depth_noise}
    if config.asset is not None:
        from tasks.assets.urdf import load_urdf_asset

        kwargs["asset"] = load_urdf_asset(config.asset)
    return gym.make(config.task, obs_mode="none", control_mode="pd_joint_pos", **kwargs)


def _finger_gap(base: Any) -> float:
    return float(base.agent.robot.get_qpos()[0, 7:].sum())


def _tcp(base: Any) -> np.ndarray:
    return base.agent.tcp.pose.p[0].cpu().numpy().astype(np.float64)


def run_episode(
    env: Any, estimator: Estimator, policy: Any, seed: int, config: EvalConfig, rerun_dir: Path | None = None
) -> dict[str, Any]:
    """Run one seeded episode and return its record (JSON-able); with ``rerun_dir``, also write
    ``<rerun_dir>/<seed>.rrd``."""
    record, points = _run_episode(env, estimator, policy, seed, config)
    if rerun_dir is not None:
        from harness.rerun_log import write_episode

        rerun_dir.mkdir(parents=True, exist_ok=True)
        cloud = np.zeros((0, 3)) if points is None else points.astype(np.float64)
        write_episode(rerun_dir / f"{seed}.rrd", record, cloud, invert_pose(np.asarray(record["camera_extrinsics"])))
    return record


def make_observation(base: Any, cap: Any, seed: int, config: EvalConfig) -> Observation:
    """What an estimator sees of a rendered frame: depth, mask, camera, category, goal and the
    masked cloud (``config.n_points``, resampled from the episode seed). Raises ContractError for
    an unusable frame (empty or non-finite depth)."""
    from tasks.points import object_points

    pc = object_points(cap.depth, cap.part_labels, cap.intrinsics, np.random.default_rng([seed, 17]), config.n_points)
    goal = Goal(base.target_part, base.success_amount)
    return Observation(cap.depth, cap.mask, cap.intrinsics, cap.extrinsics, TASK_CATEGORY[config.task], goal, pc.points)


def _run_episode(
    env: Any, estimator: Estimator, policy: Any, seed: int, config: EvalConfig
) -> tuple[dict[str, Any], np.ndarray | None]:
    """The episode's record and the observed cloud (camera frame; None if there was none)."""
    from tasks.points import visible_ratios

    t_start = time.perf_counter()
    points: np.ndarray | None = None
    env.reset(seed=seed)
    base = env.unwrapped
    record: dict[str, Any] = {
        "seed": seed,
        "instance": base.asset.instance_id,
        "target_part": base.target_part,
        "success": False,
        "failure": None,
        "error": None,
    }
    cap = base.capture()
    gt_world = base.ground_truth()
    record["ground_truth"] = gt_world.to_dict()
    record["camera_extrinsics"] = cap.extrinsics.tolist()
    record["visible_ratio"] = dict(
        zip(base.asset.part_names, visible_ratios(cap.part_labels, base.amodal_pixel_counts()).tolist(), strict=True)
    )
    timing = {"estimate_s": 0.0, "policy_s": 0.0, "sim_s": 0.0}
    record["timing"] = timing
    try:
        obs = make_observation(base, cap, seed, config)
    except ContractError as exc:
        record.update(failure="bad_observation", error=str(exc))
        return _finish(record, base, t_start), points
    points = obs.points
    estimator.reset(seed)
    if is_privileged(estimator):
        estimator.receive_ground_truth(gt_world.transformed(cap.extrinsics))
    t0 = time.perf_counter()
    try:
        est_cam = estimator.estimate(obs)
        if not isinstance(est_cam, ArticulationEstimate):
            raise ContractError(f"estimate() returned {type(est_cam).__name__}, not ArticulationEstimate")
        est_world = est_cam.transformed(invert_pose(cap.extrinsics))
        est_world.part(base.target_part)
        est_world.joint_of(base.target_part)
    except Exception as exc:  # an estimator's failure is recorded, never fatal
        timing["estimate_s"] = time.perf_counter() - t0
        record.update(failure="estimator_failure", error=f"{type(exc).__name__}: {exc}")
        return _finish(record, base, t_start), points
    timing["estimate_s"] = time.perf_counter() - t0
    record["estimate"] = est_world.to_dict()
    record["errors"] = articulation_errors(est_world, gt_world)
    from policies.grasp_pull import PolicyError

    t0 = time.perf_counter()
    robot_base = pose_from_wxyz(base.agent.robot.pose.p[0].cpu().numpy(), base.agent.robot.pose.q[0].cpu().numpy())
    qpos = base.agent.robot.get_qpos()[0, :7].cpu().numpy().astype(np.float64)
    try:
        plan = policy.plan(est_world, base.target_part, qpos, robot_base)
    except PolicyError as exc:
        timing["policy_s"] = time.perf_counter() - t0
        record.update(failure="no_ik_solution", error=str(exc))
        return _finish(record, base, t_start), points
    timing["policy_s"] = time.perf_counter() - t0
    record["plan"] = {
        "strategy": plan.strategy,
        "tilt_deg": plan.tilt_deg,
        "grasp_point": plan.grasp_point.tolist(),
        "waypoints": plan.waypoints().tolist(),
    }
    record["failure"] = _execute(env, base, plan, timing, record)
    return _finish(record, base, t_start), points


def _execute(env: Any, base: Any, plan: Any, timing: dict[str, float], record: dict[str, Any]) -> str | None:
    """Play the plan; returns the failure class, or None on success."""
    t0 = time.perf_counter()
    tcp_trace: list[list[float]] = []
    progress_trace: list[float] = []
    gap_after_grasp: float | None = None
    grasp_error: float | None = None
    slipped = False
    success = truncated = False
    for seg in plan.segments:
        action = np.r_[seg.qpos_arm, seg.gripper].astype(np.float32)
        for _ in range(seg.steps):
            _, _, terminated, truncated, info = env.step(action)
            tcp_trace.append(_tcp(base).tolist())
            progress_trace.append(float(info["progress"][0]))
            success = bool(info["success"][0])
            if success or truncated or bool(terminated):
                break
        if seg.phase == "approach" and grasp_error is None and np.allclose(seg.tcp, plan.grasp_point):
            grasp_error = float(np.linalg.norm(_tcp(base) - plan.grasp_point))
        if seg.phase == "grasp":
            gap_after_grasp = _finger_gap(base)
        if (
            seg.phase == "pull"
            and plan.strategy == "pull"
            and gap_after_grasp is not None
            and gap_after_grasp > 0.003
            and _finger_gap(base) < 0.002
        ):
            slipped = True
        if success or truncated:
            break
    timing["sim_s"] = time.perf_counter() - t0
    record["trace"] = {"tcp": tcp_trace, "progress": progress_trace}
    record["steps"] = len(tcp_trace)
    record["grasp_tracking_error_m"] = grasp_error
    if success:
        return None
    if grasp_error is not None and grasp_error > 0.03:
        return "collision"
    if plan.strategy == "pull":
        if gap_after_grasp is not None and gap_after_grasp < 0.002:
            return "missed_grasp"
        if slipped:
            return "grasp_slipped"
    elif max(progress_trace, default=0.0) < np.deg2rad(5.0):
        return "missed_grasp"
    return "timeout"


def _finish(record: dict[str, Any], base: Any, t_start: float) -> dict[str, Any]:
    info = base.evaluate()
    record["success"] = bool(info["success"][0]) and record["failure"] is None
    record["progress"] = float(info["progress"][0])
    record["timing"]["episode_s"] = time.perf_counter() - t_start
    return _jsonable(record)  # type: ignore[no-any-return]


def _check_estimator(out: Path, estimator: Estimator, has_records: bool) -> None:
    """Refuse to add episodes of another estimator (same spec, other weights) to a run."""
    options = json.loads(json.dumps(estimator_config(estimator)))
    path, summary = out / "estimator.json", out / "summary.json"
    old = None  # the options the recorded episodes were run with
    if has_records:
        if path.exists():
            old = json.loads(path.read_text())
        elif summary.exists():  # runs written before estimator.json
            old = json.loads(summary.read_text()).get("provenance", {}).get("estimator_options")
    if old is not None and old != options:
        changed = sorted(k for k in set(old) | set(options) if old.get(k) != options.get(k))
        raise RunError(
            f"{out} holds episodes of another estimator (changed: "
            + ", ".join(f"{k} {old.get(k)!r} -> {options.get(k)!r}" for k in changed)
            + "); use a new --out or delete it"
        )
    path.write_text(json.dumps(options, indent=2))


def provenance(config: EvalConfig, estimator: Estimator) -> dict[str, Any]:
    """Resolved configuration, seeds, git revision and package versions of a run."""
    from importlib import metadata

    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, cwd=Path(__file__).parent
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        rev = "unknown"
    versions: dict[str, str | None] = {}
    for pkg in ("apeloop", "mani-skill", "sapien", "torch", "numpy", "mink", "mujoco", "gymnasium"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "config": dataclasses.asdict(config),
        "estimator_options": estimator_config(estimator),
        "seeds": episode_seeds(config.seed, config.episodes),
        "git_revision": rev,
        "versions": versions,
        "python": platform.python_version(),
        "schema_version": SCHEMA_VERSION,
    }


def summarize_run(records: list[dict[str, Any]], config: EvalConfig, prov: dict[str, Any]) -> dict[str, Any]:
    """Aggregate episode records into the run summary."""
    n = len(records)
    wins = sum(bool(r["success"]) for r in records)
    lo, hi = wilson_interval(wins, n)
    # Part and joint names from any episode that got as far as the ground truth (a worker that
    # died before it records none); every episode counts in every metric either way.
    gt: dict[str, Any] = next((r["ground_truth"] for r in records if "ground_truth" in r), {"parts": [], "joints": []})
    gt_parts = [p["name"] for p in gt["parts"]]
    gt_joints = [j["child"] for j in gt["joints"]]

    def part_values(name: str, key: str) -> list[float | None]:
        return [r.get("errors", {}).get("parts", {}).get(name, {}).get(key) for r in records]

    def joint_values(name: str, key: str) -> list[float | None]:
        return [r.get("errors", {}).get("joints", {}).get(name, {}).get(key) for r in records]

    per_part = {
        p: {
            "rotation_error_deg": summarize(part_values(p, "rotation_error_deg")),
            "translation_error_m": summarize(part_values(p, "translation_error_m")),
        }
        for p in gt_parts
    }
    per_joint = {
        j: {k: summarize(joint_values(j, k)) for k in ("axis_angle_error_deg", "axis_distance_error_m", "state_error")}
        for j in gt_joints
    }
    revolute = [j["child"] for j in gt["joints"] if j["type"] == "revolute"]
    failures: dict[str, int] = {}
    for r in records:
        if r["failure"]:
            failures[r["failure"]] = failures.get(r["failure"], 0) + 1
    acc = [
        all(r.get("errors", {}).get("parts", {}).get(p, {}).get("within_5deg_5cm", False) for p in gt_parts)
        for r in records
    ]
    return _jsonable(
        {
            "task": config.task,
            "estimator": config.estimator,
            "episodes": n,
            "successes": wins,
            "success_rate": wins / n if n else 0.0,
            "success_ci95": [lo, hi],
            "failures": failures,
            "estimator_failures": failures.get("estimator_failure", 0),
            "metrics": {
                "rotation_error_deg": summarize([v for p in gt_parts for v in part_values(p, "rotation_error_deg")]),
                "translation_error_m": summarize([v for p in gt_parts for v in part_values(p, "translation_error_m")]),
                "axis_angle_error_deg": summarize(
                    [v for j in gt_joints for v in joint_values(j, "axis_angle_error_deg")]
                ),
                "axis_distance_error_m": summarize(
                    [v for j in revolute for v in joint_values(j, "axis_distance_error_m")]
                ),
                "state_error": summarize([v for j in gt_joints for v in joint_values(j, "state_error")]),
                "all_parts_5deg_5cm": float(np.mean(acc)) if acc else 0.0,
            },
            "per_part": per_part,
            "per_joint": per_joint,
            "timing": {
                key: float(np.median([r["timing"][key] for r in records])) if records else None
                for key in ("estimate_s", "policy_s", "sim_s", "episode_s")
            },
            "provenance": prov,
        }
    )


def _read_records(path: Path) -> list[dict[str, Any]]:
    records: list[dict[str, Any]] = []
    if not path.exists():
        return records
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            # A run killed while writing leaves at most one torn last line: drop it (it is rerun).
            if i != len(lines) - 1:
                raise RunError(f"{path}: line {i + 1} is not valid JSON") from None
    return records


def _records(
    config: EvalConfig, seeds: list[int], workers: int, episode_timeout: float, rerun_dir: Path | None
) -> Iterable[dict[str, Any]]:
    if workers <= 0:  # in this process, no watchdog (tests, debugging)
        from policies.grasp_pull import GraspPullPolicy

        env = make_task_env(config)
        estimator, policy = make_estimator(config.estimator), GraspPullPolicy()
        try:
            for seed in seeds:
                yield run_episode(env, estimator, policy, seed, config, rerun_dir)
        finally:
            env.close()
        return
    from harness.workers import run_parallel

    yield from run_parallel(config, seeds, workers, episode_timeout, rerun_dir=rerun_dir)


def run_eval(
    config: EvalConfig,
    out: Path,
    on_episode: Callable[[dict[str, Any], int, int], None] | None = None,
    workers: int = 0,
    episode_timeout: float = 120.0,
    rerun: bool = False,
) -> dict[str, Any]:
    """Run (or resume) an evaluation into ``out``; returns the summary.

    Args:
        config: What to evaluate.
        out: Output directory (created; resumed if it holds the same run).
        on_episode: Called after each episode with (record, episodes done, episodes wanted).
        workers: Worker processes, each watched per episode (0: run in this process).
        episode_timeout: Watchdog limit per episode, seconds (workers > 0).
        rerun: Also write one rerun recording per episode to ``out/rerun/<seed>.rrd``.
    """
    estimator = make_estimator(config.estimator)
    if config.asset is not None:
        from tasks.assets.urdf import load_urdf_asset

        load_urdf_asset(config.asset)  # a broken asset fails here, before anything is written
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise RunError(f"cannot write to output directory {out}: {exc}") from exc
    cfg_path = out / "config.json"
    cfg = dataclasses.asdict(config)
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        if {k: v for k, v in old.items() if k != "episodes"} != {k: v for k, v in cfg.items() if k != "episodes"}:
            raise RunError(f"{out} holds results of another run ({old}); use a new --out or the same settings")
    episodes_path = out / "episodes.jsonl"
    records = _read_records(episodes_path)
    _check_estimator(out, estimator, bool(records))
    cfg_path.write_text(json.dumps(cfg, indent=2))
    wanted = episode_seeds(config.seed, config.episodes)
    done = {r["seed"] for r in records}
    with episodes_path.open("w") as fh:  # rewrite without a torn line, then append
        for r in records:
            fh.write(json.dumps(r) + "\n")
    todo = [s for s in wanted if s not in done]
    with episodes_path.open("a") as fh:
        for record in _records(config, todo, workers, episode_timeout, out / "rerun" if rerun else None):
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            records.append(record)
            if on_episode is not None:
                on_episode(record, len(records), len(wanted))
    by_seed = {r["seed"]: r for r in records}
    ordered = [by_seed[s] for s in wanted if s in by_seed]
    summary = summarize_run(ordered, config, provenance(config, estimator))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
