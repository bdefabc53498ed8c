"""The orchestration layer: configuration, one episode, workers, records and runs.

It reaches tasks, policies and estimators only by name, through the registries of
:mod:`harness.contract.registry` (see :mod:`harness.eval.factory`).
"""

from harness.eval.config import PRESETS, EvalConfig, HarnessError, RunError, episode_seeds
from harness.eval.records import EpisodeRecord, Run, RunSummary, load_run, scan_records
from harness.eval.runner import run_eval

__all__ = [
    "PRESETS",
    "EpisodeRecord",
    "EvalConfig",
    "HarnessError",
    "Run",
    "RunError",
    "RunSummary",
    "episode_seeds",
    "load_run",
    "run_eval",
    "scan_records",
]
