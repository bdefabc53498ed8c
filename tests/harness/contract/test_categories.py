"""Category facts and their validation."""

from __future__ import annotations

import math

import pytest

from harness.contract import CategorySpec, ContractError
from tasks.kits import DRAWER, LAPTOP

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
    assert DRAWER.root == "body" and DRAWER.children == ("drawer_0", "drawer_1", "drawer_2", "drawer_3")
    assert list(DRAWER.child_counts) == [1, 2, 3, 4] and list(LAPTOP.child_counts) == [1]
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


def test_an_object_has_a_prefix_of_its_categorys_children() -> None:
    assert DRAWER.layout(1) == ("body", "drawer_0") and DRAWER.layout(4) == DRAWER.parts
    assert DRAWER.layout_problem(("body", "drawer_0", "drawer_1")) is None
    assert LAPTOP.layout_problem(("base", "lid")) is None
    for bad, message in [
        (("body",), "a drawer has 1 to 4 movable part(s), these parts name 0: body"),
        (("body", "drawer_1"), "a drawer with 1 movable part(s) has the parts body, drawer_0, not body, drawer_1"),
        (("body", "drawer_1", "drawer_0"), "has the parts body, drawer_0, drawer_1, not body, drawer_1, drawer_0"),
        (("body", *(f"drawer_{i}" for i in range(5))), "these parts name 5"),
    ]:
        problem = DRAWER.layout_problem(bad)
        assert problem is not None and message in problem
    assert LAPTOP.layout_problem(("base", "lid", "lid_2")) == (
        "a laptop has 1 movable part(s), these parts name 2: base, lid, lid_2"
    )
    with pytest.raises(ContractError, match=r"a drawer has 1 to 4 movable part\(s\), not 5"):
        DRAWER.layout(5)
    with pytest.raises(ContractError, match=r"a laptop has 1 movable part\(s\), not 0"):
        LAPTOP.layout(0)
    with pytest.raises(ContractError, match=r"min_children must be within \[1, 2\], got 3"):
        CategorySpec("x", "X-v0", ("a", "b", "c"), "revolute", (0.0, 1.0), 0.5, "r", min_children=3)
    assert CategorySpec("x", "X-v0", ("a", "b", "c"), "revolute", (0.0, 1.0), 0.5, "r").child_counts == range(2, 3)
