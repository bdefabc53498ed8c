"""One root exception for the tasks package, under apeloop's root."""

from __future__ import annotations

import pytest

import tasks
from harness.contract import ApeloopError
from tasks.assets.splits import SplitError
from tasks.assets.urdf import UrdfError
from tasks.errors import TaskError
from tasks.noise import NoiseError

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("cls", [SplitError, UrdfError, NoiseError])
def test_every_tasks_error_is_a_task_error(cls: type[Exception]) -> None:
    assert issubclass(cls, TaskError)


def test_task_error_is_an_apeloop_error_and_a_value_error() -> None:
    assert issubclass(TaskError, ApeloopError) and issubclass(TaskError, ValueError)
    assert tasks.TaskError is TaskError
