"""The task boundary: the members the episode loop may call, checked with the missing ones
named, and a step's info read into a typed result, batched or plain, with a missing key named."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from harness.contract import ContractError, StepResult, Task, check_task

pytestmark = pytest.mark.unit


class _Batched:
    """A ManiSkill-like value batched over one environment (torch tensors have ``cpu()``)."""

    def __init__(self, value: Any) -> None:
        self.value = np.array([value])

    def cpu(self) -> np.ndarray:
        return self.value


@pytest.mark.parametrize(
    ("info", "expected"),
    [
        ({"success": np.array([True]), "progress": np.array([0.25])}, StepResult(True, 0.25, False)),
        ({"success": False, "progress": 0.1, "unstable": True}, StepResult(False, 0.1, True)),
        ({"success": _Batched(True), "progress": _Batched(0.5), "unstable": _Batched(False)}, StepResult(True, 0.5)),
        ({"success": np.array([1]), "progress": np.float32(0.125)}, StepResult(True, 0.125)),
    ],
)
def test_a_step_info_reads_as_a_typed_result(info: dict[str, Any], expected: StepResult) -> None:
    got = StepResult.from_info(info)
    assert got == expected
    assert type(got.success) is bool and type(got.progress) is float and type(got.unstable) is bool


def test_an_info_without_success_or_progress_names_what_it_lacks() -> None:
    with pytest.raises(ContractError, match=r"lacks progress \(it has reward, success\)"):
        StepResult.from_info({"success": np.array([True]), "reward": 1.0})
    with pytest.raises(ContractError, match="lacks success, progress"):
        StepResult.from_info({})


def test_a_task_without_a_member_of_the_protocol_is_named() -> None:
    class Partial:
        instance_id, target_part, goal = "x", "lid", None

        def capture(self) -> Any: ...
        def ground_truth(self) -> Any: ...
        def observe(self, capture: Any, n_points: int) -> Any: ...
        def evaluate(self) -> Any: ...

    with pytest.raises(ContractError, match="task Partial lacks visible_ratio, robot_state of the Task protocol"):
        check_task(Partial())

    class Whole(Partial):
        def visible_ratio(self, capture: Any) -> Any: ...
        def robot_state(self) -> Any: ...

    task = Whole()
    assert check_task(task) is task and isinstance(task, Task)
