"""The estimator protocol.

An estimator receives an :class:`~harness.contract.types.Observation` and returns an
:class:`~harness.contract.types.ArticulationEstimate` in the camera frame. Nothing else is handed
to it: only apeloop's own oracles, listed by class in :data:`harness.eval.factory.PRIVILEGED`,
get the one ground-truth channel, :meth:`Estimator.receive_ground_truth`, opened by the episode
before each estimate; every other estimator runs in its own process
(:mod:`harness.remote.server`), out of reach of the simulator. Estimators are named by spec
strings ``NAME[:key=value,...]`` and found in :data:`~harness.contract.registry.ESTIMATORS`.
"""

from __future__ import annotations

import abc

from harness.contract.errors import ApeloopError
from harness.contract.types import ArticulationEstimate, Observation


class EstimatorError(ApeloopError, RuntimeError):
    """An estimator was misconfigured or failed on an input."""


def check_flag(owner: str, name: str, value: object) -> bool:
    """An on/off option from a spec string (``true`` or ``false``, any case); a clear
    :class:`EstimatorError` for anything else (``upright=1``, ``upright=yes``)."""
    if not isinstance(value, bool):
        raise EstimatorError(f"{owner}: {name} must be true or false, got {value!r}")
    return value


class Estimator(abc.ABC):
    """Base class of every estimator.

    Subclasses take their options as keyword arguments (from the spec string) and implement
    :meth:`estimate`. Episodes are independent: :meth:`reset` is called with the episode seed
    before each one, for estimators that draw random numbers.
    """

    def prepare(self, category: str) -> None:  # noqa: B027  (optional hook)
        """Get ready for observations of ``category`` before any episode runs: load and check
        weights, refuse what would make every estimate fail (raise :class:`EstimatorError`)."""

    def reset(self, seed: int) -> None:  # noqa: B027  (optional hook)
        """Start a new episode (seed it, clear caches)."""

    def close(self) -> None:  # noqa: B027  (optional hook)
        """Release what the estimator holds (processes, devices); called once, after the last episode."""

    def receive_ground_truth(self, ground_truth: ArticulationEstimate) -> None:
        """apeloop's own oracles only (by class, :data:`harness.eval.factory.PRIVILEGED`; no flag
        or subclass grants it): the ground truth of the coming observation (camera frame)."""
        raise EstimatorError(f"{type(self).__name__} is not privileged and cannot receive ground truth")

    @abc.abstractmethod
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        """Estimate every part and joint of the object in ``obs`` (camera frame)."""
