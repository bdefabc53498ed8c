"""Where the tasks' depth camera looks from: a rig fixed to the robot's table, or a wide preset.

The default (``viewpoint="rig"``) is a lab's set-up: the camera is mounted in the robot's world
frame and the object stands wherever the episode put it, so the object's yaw and position on
the table reach the camera frame. ``viewpoint="wide"`` draws a viewpoint around the object
instead (a wider spread of views than a robot's rig, as estimator benchmarks use); the
harness's closed-loop numbers use the rig.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from harness.contract.geometry import FloatArray


@dataclasses.dataclass(frozen=True)
class CameraRig:
    """A depth camera mounted on the robot's table, as in a lab.

    Attributes:
        eye: Nominal camera position, world frame (the robot's: x forward, z up), metres.
        target: Nominal point it looks at, world frame, metres.
        eye_jitter: Half-width of the uniform jitter of the eye per axis (re-mounting, a
            nudged tripod), metres.
        target_jitter: Half-width of the uniform jitter of the look-at point per axis, metres.
    """

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    eye_jitter: float = 0.03
    target_jitter: float = 0.03

    def sample(self, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """(eye, target) of one episode."""
        eye = np.asarray(self.eye) + rng.uniform(-self.eye_jitter, self.eye_jitter, size=3)
        return eye, np.asarray(self.target) + rng.uniform(-self.target_jitter, self.target_jitter, size=3)


@dataclasses.dataclass(frozen=True)
class ViewSphere:
    """Viewpoints drawn around the object: the ``wide`` preset, for estimator benchmarks.

    The eye lies at ``distance`` from the object's centre, turned by ``azimuth_deg`` about the
    vertical from the rig's direction, at ``elevation_deg`` above the table; it looks at the
    centre, jittered by ``target_jitter`` per axis. All uniform.
    """

    azimuth_deg: tuple[float, float] = (-75.0, 75.0)
    elevation_deg: tuple[float, float] = (15.0, 65.0)
    distance: tuple[float, float] = (0.7, 1.3)
    target_jitter: float = 0.03

    def sample(
        self, rng: np.random.Generator, centre: FloatArray, rig_direction: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """(eye, target) around ``centre``; azimuth 0 is the horizontal ``rig_direction``."""
        base = float(np.arctan2(rig_direction[1], rig_direction[0]))
        az = base + np.deg2rad(rng.uniform(*self.azimuth_deg))
        el = np.deg2rad(rng.uniform(*self.elevation_deg))
        d = rng.uniform(*self.distance)
        eye = np.asarray(centre) + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return eye, np.asarray(centre) + rng.uniform(-self.target_jitter, self.target_jitter, size=3)


WIDE_VIEWPOINT = ViewSphere()
