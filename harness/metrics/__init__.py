"""Pose errors and statistics: pure functions of numbers, contract types and episode outcomes."""

from harness.metrics.pose import (
    ArticulationErrors,
    JointErrors,
    PartErrors,
    articulation_errors,
    axis_angle_error_deg,
    axis_distance_m,
    rotation_error_deg,
    translation_error_m,
)
from harness.metrics.stats import bootstrap_median_ci, mcnemar_exact, spearman, summarize, wilson_interval

__all__ = [
    "ArticulationErrors",
    "JointErrors",
    "PartErrors",
    "articulation_errors",
    "axis_angle_error_deg",
    "axis_distance_m",
    "bootstrap_median_ci",
    "mcnemar_exact",
    "rotation_error_deg",
    "spearman",
    "summarize",
    "translation_error_m",
    "wilson_interval",
]
