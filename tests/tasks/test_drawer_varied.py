"""Procedural cabinets of varied layout (the varied/... splits): counts, names in the order of
docs/parts.md, handles on their fronts, reach and travel, and splits apart from the classic."""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest

from tasks.assets.asset import ProceduralAsset
from tasks.assets.import_rules import DRAWER_REACH
from tasks.assets.splits import SplitError, make_instance, split_size
from tasks.kits import DRAWER

pytestmark = pytest.mark.unit
N = 120


@pytest.fixture(scope="module")
def cabinets() -> list[ProceduralAsset]:
    return [ProceduralAsset(make_instance("drawer", "varied/test", i)) for i in range(N)]


def test_every_layout_and_count_is_drawn(cabinets: list[ProceduralAsset]) -> None:
    seen = Counter((a.spec.params["layout"], len(a.part_names) - 1) for a in cabinets)
    assert {n for _, n in seen} == {1, 2, 3, 4}
    assert {lay for lay, _ in seen} == {"stack", "pair", "door"}
    assert {a.spec.params["handle_shape"] for a in cabinets} == {"bar", "round"}
    assert any(float(a.spec.params["handle_length"]) < 0.05 for a in cabinets)  # knobs
    for a in cabinets:
        assert DRAWER.layout_problem(a.part_names) is None


def test_drawers_are_named_top_to_bottom_then_left_to_right(cabinets: list[ProceduralAsset]) -> None:
    for a in cabinets:
        centres = [a.closed_poses[p][:3, 3] for p in a.part_names[1:]]
        for prev, cur in itertools.pairwise(centres):
            same_row = abs(prev[2] - cur[2]) < 1e-9
            # lower, or in the same row and further to the viewer's right (larger body y)
            assert cur[2] < prev[2] or (same_row and cur[1] > prev[1]), a.instance_id


def test_handles_sit_on_their_fronts_and_drawers_fit_the_task(cabinets: list[ProceduralAsset]) -> None:
    for a in cabinets:
        body = a.extents["body"]
        for p in a.part_names[1:]:
            e, h, pose = a.extents[p], a.handles[p], a.closed_poses[p]
            reach = np.abs(h.center[1:]) + np.array([h.length / 2, 0.0])
            assert np.all(reach <= e[1:] + 1e-9), (a.instance_id, p)
            assert h.center[0] > 0.5 * e[0]  # at the front of the part's box
            assert body[2] + pose[2, 3] <= DRAWER_REACH  # within the Panda's reach
            (joint,) = [j for j in a.spec.joints if j.child == p]
            assert joint.limits[1] >= DRAWER.success_amount  # opens far enough to succeed


def test_the_varied_family_is_seeded_apart_and_its_errors_name_the_splits() -> None:
    assert split_size("drawer", "varied/test") == split_size("drawer", "test") == 200
    classic, varied = make_instance("drawer", "test", 5), make_instance("drawer", "varied/test", 5)
    assert classic.instance_id == "drawer/test/5" and varied.instance_id == "drawer/varied/test/5"
    assert "layout" not in classic.params and len(classic.part_names) == 4
    with pytest.raises(SplitError, match=r"split family 'varied' has no 'laptop'"):
        split_size("laptop", "varied/test")
    with pytest.raises(SplitError, match=r"unknown split family 'odd'"):
        make_instance("drawer", "odd/test", 0)
    with pytest.raises(SplitError, match=r"unknown split 'varied/dev'; choose one of .*'varied/test'"):
        split_size("drawer", "varied/dev")


def test_a_family_instance_is_a_pure_function_and_a_bad_index_or_category_is_named() -> None:
    """``make_instance`` of the varied family draws the same cabinet every time (its generator is
    seeded by category, split and index), and the errors say the valid range and categories."""
    import pickle

    from tasks.assets.splits import instance_seed

    first, again = (pickle.dumps(make_instance("drawer", "varied/test", 3)) for _ in range(2))
    assert first == again and first != pickle.dumps(make_instance("drawer", "varied/test", 4))
    n = split_size("drawer", "test")
    with pytest.raises(SplitError, match=rf"^instance index {n} outside split 'test' \(0\.\.{n - 1}\)$"):
        instance_seed("drawer", "test", n)
    with pytest.raises(SplitError, match=r"^unknown category 'fridge'; choose one of \['door', 'drawer', 'laptop'\]$"):
        instance_seed("fridge", "test", 0)
