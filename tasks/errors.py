"""The root of every error the tasks package raises on purpose."""

from __future__ import annotations

from harness.contract.errors import ApeloopError


class TaskError(ApeloopError, ValueError):
    """A task was configured with a value it cannot use (an unknown split, noise preset or
    instance, a user asset that cannot be loaded or does not fit the task...). Every exception
    of :mod:`tasks` derives from it; the message is one line and names the bad value or file."""
