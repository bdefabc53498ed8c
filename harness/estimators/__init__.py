"""apeloop's built-in estimators: the ground-truth ``oracle`` and ``noisy-oracle`` (upper bounds and
tolerance curves) and the uninformed ``dummy`` (a floor), registered like any plugin."""

from harness.estimators.dummy import DummyEstimator
from harness.estimators.oracle import NoisyOracleEstimator, OracleEstimator

__all__ = ["DummyEstimator", "NoisyOracleEstimator", "OracleEstimator"]
