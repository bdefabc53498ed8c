"""The root of every error the DICArt package raises on purpose, and its subclasses.

:class:`DICArtError` derives from :class:`~harness.contract.errors.ApeloopError`, so the
``apeloop`` command line turns any of them into one line and exit status 2. Every message is
one line and names the bad value, file or the valid choices.
"""

from __future__ import annotations

from harness.contract.errors import ApeloopError
from harness.contract.estimator import EstimatorError


class DICArtError(ApeloopError):
    """Root of DICArt's own errors."""


class ConfigError(DICArtError, ValueError):
    """A configuration or option has an unknown key or a value it cannot use."""


class CheckpointError(DICArtError, ValueError):
    """A checkpoint is missing, corrupt, for another category, or was written with another
    configuration than the one a training run resumes with."""


class DataError(DICArtError, ValueError):
    """Bad data-generation or training-data arguments, or an unreadable dataset."""


class DICArtEstimatorError(DICArtError, EstimatorError):
    """The DICArt estimator was misconfigured or cannot estimate an observation (bad option,
    unusable checkpoint, empty point cloud). An :class:`EstimatorError` too, so the harness
    records it as an estimator failure."""
