"""The task benchmark (tasks.bench) times one task and tabulates results."""

from __future__ import annotations

import pytest

from tasks import bench

pytestmark = pytest.mark.sim


def test_time_task_reports_positive_rates() -> None:
    r = bench._time_task("OpenLaptop-v2", resets=1, steps=3, repeats=1)
    assert set(r) == {"reset_render_s", "steps_per_s"} and r["reset_render_s"] > 0 and r["steps_per_s"] > 0


def test_format_table_has_one_row_per_task() -> None:
    table = bench.format_table(
        {
            "PushCube-v1": {"reset_render_s": 0.1, "steps_per_s": 500.0},
            "OpenDrawer-v2": {
                "reset_render_s": 0.2,
                "steps_per_s": 250.0,
                "reset_render_ratio": 2.0,
                "steps_ratio": 0.5,
            },
        }
    )
    lines = table.splitlines()
    assert len(lines) == 3 and lines[2].split() == ["OpenDrawer-v2", "0.2000", "2.00", "250.0", "0.50"]
