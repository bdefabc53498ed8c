"""Category facts and their validation."""

from __future__ import annotations

import math

import pytest

from harness.contract import DRAWER, LAPTOP, CategorySpec, ContractError

pytestmark = pytest.mark.unit


def _spec(**changes: object) -> CategorySpec:
    fields: dict[str, object] = dict(
        name="box",
        task_id="OpenBox-v1",
        parts=("body", "lid"),
        joint_type="revolute",
        joint_limits=(0.0, 1.0),
        success_amount=0.5,
        success_rule="the lid opened",
    )
    fields.update(changes)
    return CategorySpec(**fields)  # type: ignore[arg-type]


def test_builtin_categories() -> None:
    assert DRAWER.root == "body" and DRAWER.children == ("drawer_0", "drawer_1", "drawer_2")
    assert DRAWER.joint_type == "prismatic" and DRAWER.task_id == "OpenDrawer-v2"
    assert LAPTOP.root == "base" and LAPTOP.children == ("lid",)
    assert LAPTOP.joint_type == "revolute" and LAPTOP.task_id == "OpenLaptop-v2"
    assert LAPTOP.joint_limits == pytest.approx((0.0, math.radians(150.0)))
    assert LAPTOP.success_amount == pytest.approx(math.radians(110.0))
    for spec in (DRAWER, LAPTOP):
        lo, hi = spec.joint_limits
        assert lo < spec.success_amount <= hi  # success is reachable within the limits
        assert spec.parts == (spec.root, *spec.children)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"parts": ("body",)}, "needs a root and children"),
        ({"parts": ("body", "lid", "lid")}, "distinct names"),
        ({"joint_type": "screw"}, "joint type 'screw'"),
        ({"joint_limits": (1.0, 0.0)}, "ordered"),
        ({"joint_limits": (0.5, 0.5)}, "ordered"),
    ],
)
def test_invalid_categories_are_refused(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ContractError, match=message):
        _spec(**changes)


def test_a_valid_custom_category() -> None:
    spec = _spec(parts=("frame", "door_0", "door_1"), joint_type="prismatic")
    assert spec.root == "frame" and spec.children == ("door_0", "door_1")
