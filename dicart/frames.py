"""The frame DICArt reads and predicts in.

``camera`` (the first checkpoints): the camera frame itself. ``gravity`` (the default since the
tasks' camera stands fixed to the robot's table): the camera frame turned by the camera's known
rotation into the world's axes, cycled so that the model's x axis is the world's y, its y the
world's z (up) and its z the world's x. Translations stay relative to the cloud's centroid.

Why: the pose tokens are extrinsic ``zyx`` Euler angles, which lose a degree of freedom when a
part's z axis lies along the frame's x axis. In a camera frame that happens to a laptop's lid
(its z axis sweeps the vertical plane through the laptop's front-back line as it opens)
whenever the camera looks along the hinge; the world's y axis is the hinge's direction only
for a laptop turned 90 degrees away from the robot, so in the ``gravity`` frame every part of
both categories keeps its middle angle far from the lock, whatever the viewpoint. The
extrinsics are part of every observation: a robot knows where its camera is.
"""

from __future__ import annotations

import numpy as np

FRAMES = ("camera", "gravity")
"""The frames a checkpoint may be trained in."""

_CYCLE = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # model x, y, z = world y, z, x


def model_rotation(frame: str, extrinsics: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) that maps camera-frame vectors into the model's frame.

    Args:
        frame: One of :data:`FRAMES`.
        extrinsics: (4, 4) or (..., 4, 4) world-to-camera poses (OpenCV).

    Returns:
        (3, 3) or (..., 3, 3) rotations F, so that v_model = F v_camera.
    """
    e = np.asarray(extrinsics, dtype=np.float64)
    if frame == "camera":
        return np.broadcast_to(np.eye(3), (*e.shape[:-2], 3, 3)).copy()
    if frame != "gravity":
        raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
    # camera-to-world rotation is R_e^T; then the cycle of the world's axes
    return np.einsum("ij,...kj->...ik", _CYCLE, e[..., :3, :3])


def to_model_frame(data: dict[str, np.ndarray], frame: str) -> dict[str, np.ndarray]:
    """A dataset (:func:`dicart.data.load_dataset`) with points, poses, axes and pivots
    turned into the model's frame (about the camera's origin: centroid-relative quantities are
    unchanged up to the rotation).

    Raises:
        KeyError: the ``gravity`` frame and a dataset without ``extrinsics`` (written before
            data generation stored them).
    """
    if frame == "camera":
        return data
    f = model_rotation(frame, data["extrinsics"])  # (N, 3, 3)
    out = dict(data)
    out["points"] = np.einsum("nij,nmj->nmi", f, data["points"].astype(np.float64)).astype(np.float32)
    poses = data["poses"].astype(np.float64).copy()
    poses[:, :, :3, :] = np.einsum("nij,npjk->npik", f, poses[:, :, :3, :])
    out["poses"] = poses.astype(data["poses"].dtype)
    for key in ("axes", "pivots"):
        out[key] = np.einsum("nij,nkj->nki", f, data[key].astype(np.float64)).astype(data[key].dtype)
    return out
