"""The ground-truth estimators ``oracle`` and ``noisy-oracle``, the only privileged ones
(:data:`harness.eval.factory.PRIVILEGED` lists them by class)."""

from __future__ import annotations

import dataclasses

import numpy as np

from harness.contract import ArticulationEstimate, Estimator, EstimatorError, Observation, Part
from harness.contract.geometry import axis_angle_matrix


class OracleEstimator(Estimator):
    """Returns the ground truth: the upper bound every other estimator is measured against."""

    def __init__(self) -> None:
        self._truth: ArticulationEstimate | None = None

    def receive_ground_truth(self, ground_truth: ArticulationEstimate) -> None:
        self._truth = ground_truth

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        if self._truth is None:
            raise EstimatorError("the oracle was given no ground truth for this observation")
        truth, self._truth = self._truth, None
        return truth


def _random_unit(rng: np.random.Generator, perpendicular_to: np.ndarray | None = None) -> np.ndarray:
    v = rng.normal(size=3)
    if perpendicular_to is not None:
        v -= perpendicular_to * (v @ perpendicular_to)
    return v / np.linalg.norm(v)


class NoisyOracleEstimator(OracleEstimator):
    """Ground truth with seeded, controlled errors of fixed magnitude and random direction.

    Args:
        rot_deg: Every part is rotated by exactly this angle (degrees) about a random axis
            through its box centre.
        trans_m: Every part is moved by exactly this distance (m) in a random direction.
        axis_deg: Every joint axis is tilted by this angle (degrees) in a random direction.
        pivot_m: Every joint pivot is moved by this distance (m), perpendicular to its axis.
        state: Every joint state is off by this amount (rad or m) with a random sign.
        seed: Mixed with the episode seed, so the same episode gets the same errors.

    Raises:
        EstimatorError: a magnitude that is not a finite number >= 0 (``true`` included).
    """

    def __init__(
        self,
        rot_deg: float = 0.0,
        trans_m: float = 0.0,
        axis_deg: float = 0.0,
        pivot_m: float = 0.0,
        state: float = 0.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        for name, value in (
            ("rot_deg", rot_deg),
            ("trans_m", trans_m),
            ("axis_deg", axis_deg),
            ("pivot_m", pivot_m),
            ("state", state),
        ):
            if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value) or value < 0:
                raise EstimatorError(f"noisy-oracle: {name} must be a finite number >= 0, got {value!r}")
        self.rot_deg, self.trans_m, self.axis_deg = float(rot_deg), float(trans_m), float(axis_deg)
        self.pivot_m, self.state, self.seed = float(pivot_m), float(state), int(seed)
        self._rng = np.random.default_rng(self.seed)

    def reset(self, seed: int) -> None:
        self._rng = np.random.default_rng([self.seed, seed, 0x0A15E])

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        truth = super().estimate(obs)
        rng = self._rng
        parts = []
        for p in truth.parts:
            pose = p.pose.copy()
            pose[:3, :3] = axis_angle_matrix(_random_unit(rng), np.deg2rad(self.rot_deg)) @ pose[:3, :3]
            pose[:3, 3] += _random_unit(rng) * self.trans_m
            parts.append(Part(p.name, pose, p.extents))
        joints = []
        for j in truth.joints:
            axis = axis_angle_matrix(_random_unit(rng, j.axis), np.deg2rad(self.axis_deg)) @ j.axis
            pivot = j.pivot + _random_unit(rng, j.axis) * self.pivot_m
            state = j.state + self.state * (1.0 if rng.random() < 0.5 else -1.0)
            joints.append(dataclasses.replace(j, axis=axis / np.linalg.norm(axis), pivot=pivot, state=state))
        return ArticulationEstimate(
            truth.category,
            tuple(parts),
            tuple(joints),
            {"injected": {k: v for k, v in vars(self).items() if not k.startswith("_")}},
        )
