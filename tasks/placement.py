"""Seeds and placements shared by the tasks: the generator of each use of an episode seed, the
instance an episode draws, and a box standing on the table."""

from __future__ import annotations

import numpy as np

from harness.contract.geometry import FloatArray, make_pose, rot_z
from tasks.assets.splits import SPLIT_SIZE

OBJECT_STREAM = 4
"""The episode-seed stream that draws a user object from a collection (:func:`episode_object`)."""


def seeded_rng(seed: int, stream: int) -> np.random.Generator:
    """The generator of one use (``stream``) of an episode seed.

    Streams: 0 the procedural instance (:func:`episode_instance`); 1 the object's pose, joint
    states, target, robot start and camera; 2 the depth noise; 3 a user asset's scale; 4 the
    object of a collection (:data:`OBJECT_STREAM`); 17 the point cloud's resampling. A new use
    takes a new stream, so that the episodes of every older kind reproduce exactly.
    """
    return np.random.default_rng([seed, stream])


def episode_instance(seed: int, split: str) -> int:
    """Index of the procedural instance that episode ``seed`` draws from ``split`` (a family's
    split, ``varied/test``, has its base split's size)."""
    return int(seeded_rng(seed, 0).integers(SPLIT_SIZE[split.rsplit("/", 1)[-1]]))


def episode_object(seed: int, n: int) -> int:
    """Index of the object that episode ``seed`` draws from a collection of ``n`` (uniform, with
    replacement: each episode's object depends on its seed alone, never on the other episodes)."""
    return int(seeded_rng(seed, OBJECT_STREAM).integers(n))


def table_pose(x: float, y: float, yaw: float, half_height: float) -> FloatArray:
    """(4, 4) pose of a box centre whose box (``half_height`` tall) stands on the table."""
    return make_pose(rot_z(yaw), [x, y, half_height])


def beyond_limits(states: np.ndarray, limits: np.ndarray, share: float = 0.05, at_least: float = 0.01) -> bool:
    """Whether joint ``states`` (J,) left their ``limits`` (J, 2) by more than ``share`` of the
    range (or ``at_least``, m or rad), or are not finite: the mark of a physics blow-up (the
    solver holds a joint within a hair of its limits)."""
    states, limits = np.asarray(states, dtype=np.float64), np.asarray(limits, dtype=np.float64)
    if not np.all(np.isfinite(states)):
        return True
    tol = np.maximum(share * (limits[:, 1] - limits[:, 0]), at_least)
    return bool(np.any(states < limits[:, 0] - tol) or np.any(states > limits[:, 1] + tol))


def centre_on_part(root: FloatArray, part_in_root: FloatArray) -> FloatArray:
    """The root pose moved along its own y so that a part (its closed pose in the root frame,
    ``part_in_root``) stands where the root's centre was placed across the robot's view: the
    target drawer of a cabinet whose drawers sit to one side comes within reach as a centred
    one does. The identity for a part centred within a nanometre, as every procedural part is."""
    y = float(part_in_root[1, 3])
    if abs(y) < 1e-9:
        return root
    shift = np.eye(4)
    shift[1, 3] = -y
    return root @ shift
