"""The estimator slot: the protocol every estimator implements, and their registry.

An estimator receives an :class:`~harness.contract.Observation` and returns an
:class:`~harness.contract.ArticulationEstimate` in the camera frame. Nothing else is handed to
it: only apeloop's own oracles (``privileged = True`` in :mod:`harness.builtin_estimators`;
see :func:`is_privileged`) get the one ground-truth channel,
:meth:`Estimator.receive_ground_truth`, opened by the runner before each estimate. Estimators are named by spec strings ``NAME[:key=value,...]``.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

from harness.contract import ArticulationEstimate, Observation
from harness.registry import Registry, RegistryError, parse_spec


class EstimatorError(RuntimeError):
    """An estimator was misconfigured or failed on an input."""


class Estimator(abc.ABC):
    """Base class of every estimator.

    Subclasses take their options as keyword arguments (from the spec string) and implement
    :meth:`estimate`. Episodes are independent: :meth:`reset` is called with the episode seed
    before each one, for estimators that draw random numbers.
    """

    privileged: ClassVar[bool] = False

    def reset(self, seed: int) -> None:  # noqa: B027  (optional hook)
        """Start a new episode (seed it, clear caches)."""

    def receive_ground_truth(self, ground_truth: ArticulationEstimate) -> None:
        """Privileged estimators only: the ground truth of the coming observation (camera frame)."""
        raise EstimatorError(f"{type(self).__name__} is not privileged and cannot receive ground truth")

    @abc.abstractmethod
    def estimate(self, obs: Observation) -> ArticulationEstimate:
        """Estimate every part and joint of the object in ``obs`` (camera frame)."""


ESTIMATORS: Registry[type[Estimator]] = Registry("estimator")
ESTIMATORS.register("oracle", "harness.builtin_estimators:OracleEstimator")
ESTIMATORS.register("noisy-oracle", "harness.builtin_estimators:NoisyOracleEstimator")
ESTIMATORS.register("dummy", "harness.builtin_estimators:DummyEstimator")
ESTIMATORS.register("dicart", "dicart.estimator:DICArtEstimator")
ESTIMATORS.load_entry_points("apeloop.estimators")


PRIVILEGED_MODULE = "harness.builtin_estimators"


def is_privileged(estimator: Estimator) -> bool:
    """True only for apeloop's own oracles: a plugin cannot grant itself ground truth."""
    return bool(type(estimator).privileged) and type(estimator).__module__ == PRIVILEGED_MODULE


def make_estimator(spec: str) -> Estimator:
    """Build the estimator a spec string names, e.g. ``noisy-oracle:trans_m=0.05``."""
    name, options = parse_spec(spec)
    cls = ESTIMATORS.get(name)
    try:
        return cls(**options)
    except TypeError as exc:
        raise RegistryError(f"estimator {name!r} rejects options {options}: {exc}") from exc


def estimator_config(estimator: Estimator) -> dict[str, Any]:
    """The resolved options of an estimator, for provenance (its public attributes)."""
    return {
        k: v for k, v in vars(estimator).items() if not k.startswith("_") and isinstance(v, int | float | str | bool)
    }
