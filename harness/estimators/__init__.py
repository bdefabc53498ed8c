"""apeloop's built-in estimators: the ground-truth ``oracle`` and ``noisy-oracle`` (upper bounds and
tolerance curves), and two floors: ``mean-pose`` (the category's mean pose at the observed
centroid: what knowing the category alone is worth) and the uninformed ``dummy``; registered
like any plugin."""

from harness.estimators.dummy import DummyEstimator
from harness.estimators.mean_pose import MeanPoseEstimator
from harness.estimators.oracle import NoisyOracleEstimator, OracleEstimator

__all__ = ["DummyEstimator", "MeanPoseEstimator", "NoisyOracleEstimator", "OracleEstimator"]
