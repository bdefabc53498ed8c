"""The orchestration layer: configuration, one episode, workers, records, runs and their merges.

It reaches tasks, policies and estimators only by name, through the registries of
:mod:`harness.contract.registry` (see :mod:`harness.eval.factory`).
"""

from harness.eval.config import PRESETS, EvalConfig, HarnessError, RunError, Shard, episode_seeds, run_seeds
from harness.eval.merge import merge_shards
from harness.eval.records import EpisodeRecord, Run, RunSummary, scan_records
from harness.eval.rundir import RunDir, load_run
from harness.eval.runner import run_eval

__all__ = [
    "PRESETS",
    "EpisodeRecord",
    "EvalConfig",
    "HarnessError",
    "Run",
    "RunDir",
    "RunError",
    "RunSummary",
    "Shard",
    "episode_seeds",
    "load_run",
    "merge_shards",
    "run_eval",
    "run_seeds",
    "scan_records",
]
