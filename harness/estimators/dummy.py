"""The ``dummy`` estimator: a valid but uninformed guess, a floor for comparisons."""

from __future__ import annotations

import numpy as np

from harness.contract import (
    CATEGORIES,
    ArticulationEstimate,
    Estimator,
    EstimatorError,
    Joint,
    Observation,
    Part,
    RegistryError,
)


class DummyEstimator(Estimator):
    """Every part a 10 cm box at the point cloud's centroid, axes aligned with the camera,
    joints along the camera's x axis, for the observation's category (its registered parts)."""

    def estimate(self, obs: Observation) -> ArticulationEstimate:
        try:
            spec = CATEGORIES.get(obs.category)
        except RegistryError as exc:
            raise EstimatorError(f"dummy: {exc}") from exc
        names = spec.parts
        centre = obs.points.mean(axis=0) if len(obs.points) else np.array([0.0, 0.0, 1.0])
        pose = np.eye(4)
        pose[:3, 3] = centre
        parts = tuple(Part(n, pose, np.full(3, 0.05)) for n in names)
        joints = tuple(
            Joint(names[0], n, spec.joint_type, np.array([1.0, 0.0, 0.0]), centre, 0.0, np.array([0.0, 1.0]))
            for n in names[1:]
        )
        return ArticulationEstimate(obs.category, parts, joints)
