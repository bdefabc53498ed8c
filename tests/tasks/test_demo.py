"""The first-look demo (tasks.demo) renders seeded episodes to images and a summary."""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v2 as imageio
import pytest

from tasks import demo

pytestmark = pytest.mark.sim


def test_demo_writes_images_and_summary(tmp_path: Path) -> None:
    summary = demo.run(tmp_path, episodes=1, seed=0)
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert [r["instance"] for r in summary["OpenDrawer-v2"]] == ["drawer/test/170"]  # the reference's seed 0
    for tid, records in summary.items():
        (record,) = records
        image = imageio.imread(tmp_path / tid / "episode_0.png")
        assert image.shape == (240, 640, 3)  # depth beside the part labels
        assert record["points"] == 1024 and record["object_pixels"] > 1000
        assert all(0.0 <= v <= 1.0 for v in record["visible_ratio"].values()) and record["joints"]
