"""Reading a run's results back: everything the reports, comparisons and gate use."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any


class ResultsError(ValueError):
    """A results directory is missing, incomplete or not a run of apeloop eval."""


@dataclasses.dataclass(frozen=True)
class Run:
    """One ``apeloop eval`` output directory."""

    path: Path
    summary: dict[str, Any]
    records: list[dict[str, Any]]

    @property
    def label(self) -> str:
        return f"{self.summary['task']} / {self.summary['estimator']}"

    def by_seed(self) -> dict[int, dict[str, Any]]:
        return {r["seed"]: r for r in self.records}

    def target_error(self, record: dict[str, Any], key: str) -> float:
        """An episode's error on its target part (rotation/translation) or joint (axis); +inf for a failed estimate."""
        errs = record.get("errors")
        if not errs:
            return math.inf
        target = record["target_part"]
        if key in ("rotation_error_deg", "translation_error_m"):
            return float(errs["parts"].get(target, {}).get(key, math.inf))
        value = errs["joints"].get(target, {}).get(key)
        return math.inf if value is None else float(value)


def load_run(path: str | Path) -> Run:
    """Load ``summary.json`` and ``episodes.jsonl`` of a results directory."""
    p = Path(path)
    summary_path, episodes_path = p / "summary.json", p / "episodes.jsonl"
    if not summary_path.is_file() or not episodes_path.is_file():
        raise ResultsError(f"{p}: not an apeloop eval results directory (needs summary.json and episodes.jsonl)")
    summary = json.loads(summary_path.read_text())
    records = [json.loads(line) for line in episodes_path.read_text().splitlines() if line.strip()]
    seeds = set(summary.get("provenance", {}).get("seeds", []))
    records = [r for r in records if not seeds or r["seed"] in seeds]
    return Run(p, summary, records)
