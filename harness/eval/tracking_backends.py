"""What ``apeloop eval --report-to`` logs, and the two backends that log it: wandb and TensorBoard.

Every backend mirrors the run directory; none is read back. An episode is one flat row of
scalars (:func:`episode_row`): every scalar of its ``episodes.jsonl`` record, nested keys
joined with ``/`` (``timing/episode_s``, ``errors/parts/drawer_0/rotation_error_deg``,
``visible_ratio/lid``), arrays and lists (poses, traces, waypoints, earlier attempts) left
out, plus the episode's ``index`` in the run and the target part's errors under ``target/``.
The run is ``config.json`` and ``estimator.json`` when a backend starts, then ``summary.json``
(:func:`summary_scalars`, and its provenance) when the run ends.

Each backend imports its library when it starts, never before: ``import harness.cli`` imports
neither wandb nor TensorBoard.
"""

from __future__ import annotations

import abc
import dataclasses
import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeGuard

from harness.eval.jsonfiles import read_json
from harness.eval.records import EpisodeRecord
from harness.eval.rundir import CONFIG, ESTIMATOR, SUMMARY

Scalar = bool | int | float | str | None
Row = dict[str, Scalar]

TARGET_ERRORS = (
    "rotation_error_deg",
    "translation_error_m",
    "front_error_m",
    "axis_angle_error_deg",
    "axis_distance_error_m",
    "state_error",
)
"""The target part's errors each row carries under ``target/`` (None: no estimate, or no such
value, as for the axis distance of a prismatic joint)."""

DEFAULT_PROJECT = "apeloop"
"""The wandb project when neither ``--report-project`` nor ``WANDB_PROJECT`` names one."""


def flatten(data: Mapping[str, Any], prefix: str = "") -> Row:
    """The scalar leaves of nested mappings, their keys joined with ``/``; lists are left out."""
    out: Row = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}/"))
        elif value is None or isinstance(value, bool | int | float | str):
            out[name] = value
    return out


def episode_row(record: EpisodeRecord, index: int) -> Row:
    """One episode as a row: its index in the run, every scalar of its record as written to
    ``episodes.jsonl``, and the target part's errors (``target/<error>``)."""
    row: Row = {"index": index, **flatten(record.to_dict())}
    for key in TARGET_ERRORS:
        value = record.target_error(key)
        row.setdefault(f"target/{key}", value if math.isfinite(value) else None)
    return row


def summary_scalars(summary: Mapping[str, Any]) -> Row:
    """``summary.json`` but its provenance, flat: the Wilson 95 % interval of the success rate
    as ``success_ci95/low`` and ``success_ci95/high``."""
    body = {k: v for k, v in summary.items() if k != "provenance"}
    low, high = body.pop("success_ci95")
    return flatten({**body, "success_ci95": {"low": low, "high": high}})


def tracked_provenance(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary's provenance with its seed list (up to a million seeds) as ``seed_count``."""
    provenance = dict(summary.get("provenance", {}))
    seeds = provenance.pop("seeds", None)
    if isinstance(seeds, list):
        provenance["seed_count"] = len(seeds)
    return provenance


def _is_number(value: Scalar) -> TypeGuard[int | float]:
    """Whether ``value`` is a finite number (a bool counts: 0 or 1)."""
    return isinstance(value, int | float) and math.isfinite(value)


@dataclasses.dataclass(frozen=True)
class RunFiles:
    """What a backend mirrors when it starts: the run's directory and its configuration.

    Attributes:
        out: The run's directory.
        project: The wandb project.
        config: ``config.json``, the resolved run configuration.
        estimator: ``estimator.json``, the estimator's resolved options.
    """

    out: Path
    project: str
    config: Mapping[str, Any]
    estimator: Mapping[str, Any]

    @classmethod
    def read(cls, out: Path, project: str | None) -> RunFiles:
        """Read the configuration files of ``out`` (written before its first episode)."""
        name = project or os.environ.get("WANDB_PROJECT") or DEFAULT_PROJECT
        return cls(out, name, read_json(out / CONFIG), read_json(out / ESTIMATOR))


class Backend(abc.ABC):
    """One tracking backend; starting it (its constructor, given :class:`RunFiles`) starts its run."""

    @abc.abstractmethod
    def episode(self, index: int, row: Row) -> None:
        """Log one episode's row; ``index`` is its position in the run's seeds."""

    @abc.abstractmethod
    def finish(self, summary: Mapping[str, Any] | None) -> None:
        """Log ``summary.json`` (None: the run stopped before it was written) and close."""


class WandbBackend(Backend):
    """One wandb run per invocation, its files under ``OUT/wandb/``.

    The mode comes from the environment (``WANDB_MODE``: ``online``, ``offline``,
    ``disabled``), as do the entity and the credentials. Each episode is one ``wandb.log`` of
    ``episode/<key>`` with ``episode/index`` as its x axis; at the end, the rows as the
    ``episodes`` table, the summary's scalars as the run's summary (``run/<key>``) and the
    provenance added to its config.
    """

    def __init__(self, run: RunFiles) -> None:
        import wandb

        self._wandb = wandb
        self._rows: list[Row] = []
        self._run = wandb.init(
            project=run.project,
            dir=str(run.out),
            name=run.out.name,
            job_type="eval",
            config={**run.config, "estimator_options": dict(run.estimator), "out": str(run.out)},
            settings=wandb.Settings(console="off"),  # the terminal is apeloop's, not a record
        )
        self._run.define_metric("episode/index")
        self._run.define_metric("episode/*", step_metric="episode/index", summary="none")

    def episode(self, index: int, row: Row) -> None:
        self._run.log({f"episode/{k}": v for k, v in row.items() if v is not None})
        self._rows.append(row)

    def finish(self, summary: Mapping[str, Any] | None) -> None:
        try:
            if self._rows:
                names = list(dict.fromkeys(k for row in self._rows for k in row))
                data = [[row.get(name) for name in names] for row in self._rows]
                columns: list[str | int] = [*names]
                self._run.log({"episodes": self._wandb.Table(columns=columns, data=data, allow_mixed_types=True)})
            if summary is not None:
                self._run.summary.update({f"run/{k}": v for k, v in summary_scalars(summary).items()})
                self._run.config.update({"provenance": tracked_provenance(summary)}, allow_val_change=True)
        finally:
            self._run.finish(exit_code=0 if summary is not None else 1)


def _json_block(data: Any) -> str:
    """``data`` as an indented JSON code block (TensorBoard's text plugin renders markdown)."""
    return "```json\n" + json.dumps(data, indent=2) + "\n```"


def _outcome(row: Row) -> str:
    """One episode's outcome in words: seed, instance, target and success or failure class."""
    what = "success" if row.get("success") else f"failed: {row.get('failure')}"
    if row.get("error"):
        what += f" ({row['error']})"
    return f"seed {row.get('seed')}, {row.get('instance')}, target {row.get('target_part')}: {what}"


def _hparams(config: Mapping[str, Any]) -> dict[str, bool | int | float | str]:
    """``config.json`` as TensorBoard hyperparameters: scalars as they are, anything else as
    JSON; unset options (None) left out."""
    return {
        k: v if isinstance(v, bool | int | float | str) else json.dumps(v) for k, v in config.items() if v is not None
    }


class TensorBoardBackend(Backend):
    """Event files under ``OUT/tensorboard/``; each invocation adds its own, and TensorBoard
    shows the directory as one run.

    Each episode's numbers are scalars ``episode/<key>`` at the episode's index as the step
    (the seed is in the outcome text: a float32 scalar would round it), with its outcome as
    text (``episode/outcome``). The configuration is text (``run/config``) when the backend
    starts; at the end, the summary and the provenance are text (``run/summary``,
    ``run/provenance``) and the summary's numbers the hyperparameters' metrics (``run/<key>``),
    at the run's episode count as the step.
    """

    def __init__(self, run: RunFiles) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self._config = run.config
        self._writer = SummaryWriter(log_dir=str(run.out / "tensorboard"))
        self._writer.add_text("run/config", _json_block({"config": run.config, "estimator": run.estimator}))
        self._writer.flush()

    def episode(self, index: int, row: Row) -> None:
        for key, value in row.items():
            if key not in ("index", "seed") and _is_number(value):
                self._writer.add_scalar(f"episode/{key}", float(value), index)
        self._writer.add_text("episode/outcome", _outcome(row), index)
        self._writer.flush()  # a killed run keeps what it logged

    def finish(self, summary: Mapping[str, Any] | None) -> None:
        try:
            if summary is not None:
                step = int(summary["episodes"])
                body = {k: v for k, v in summary.items() if k != "provenance"}
                self._writer.add_text("run/summary", _json_block(body), step)
                self._writer.add_text("run/provenance", _json_block(tracked_provenance(summary)), step)
                metrics = {f"run/{k}": float(v) for k, v in summary_scalars(summary).items() if _is_number(v)}
                self._writer.add_hparams(_hparams(self._config), metrics, run_name=".", global_step=step)
        finally:
            self._writer.close()


BACKENDS: dict[str, Callable[[RunFiles], Backend]] = {"wandb": WandbBackend, "tensorboard": TensorBoardBackend}
"""The ``--report-to`` names and what starts each."""


def read_summary(out: Path) -> dict[str, Any]:
    """``summary.json`` of ``out``, as the run wrote it."""
    summary = read_json(out / SUMMARY)
    if not isinstance(summary, dict):
        raise TypeError(f"{out / SUMMARY} is not a JSON object")
    return summary
