"""The orchestration layer: configuration, one episode, workers, records, runs and their merges.

It reaches tasks, policies and estimators only by name, through the registries of
:mod:`harness.contract.registry` (see :mod:`harness.eval.factory`). The names below are its
public API, what packages beside the harness (``dicart``, plugins) use to run episodes and read
runs; its submodules are the harness's own.
"""

from harness.eval.config import PRESETS, EvalConfig, HarnessError, RunError, Shard, episode_seeds, run_seeds
from harness.eval.episode import run_episode
from harness.eval.factory import make_policy, make_task_env
from harness.eval.merge import merge_shards
from harness.eval.records import EpisodeRecord, MetricSummary, Run, RunSummary, scan_records
from harness.eval.rundir import RunDir, load_run
from harness.eval.runner import run_eval

__all__ = [
    "PRESETS",
    "EpisodeRecord",
    "EvalConfig",
    "HarnessError",
    "MetricSummary",
    "Run",
    "RunDir",
    "RunError",
    "RunSummary",
    "Shard",
    "episode_seeds",
    "load_run",
    "make_policy",
    "make_task_env",
    "merge_shards",
    "run_episode",
    "run_eval",
    "run_seeds",
    "scan_records",
]
