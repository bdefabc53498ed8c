from typing import Any

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from dicart.tokenizer import EULER, PoseTokenizer
from harness.metrics import rotation_error_deg


def _task_like_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """Camera-frame part rotations as the tasks make them: a camera pitched down 25-60 degrees
    looking at an upright object of any yaw, and lids opened 0-75 degrees about -y."""
    pitch = Rotation.from_euler("x", (-np.pi / 2 - rng.uniform(np.radians(25), np.radians(60), n))[:, None])
    yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi, n)[:, None])
    lid = Rotation.from_rotvec(np.outer(-rng.uniform(0, np.radians(75), n), [0, 1, 0]))
    return np.concatenate([(pitch * yaw).as_matrix(), (pitch * yaw * lid).as_matrix()])


def test_euler_convention_stays_away_from_gimbal_lock(task_env: Any) -> None:
    """On the tasks' own camera-frame part rotations, the middle angle keeps a wide margin."""
    rots = []
    for seed in range(25):
        task_env.reset(seed=seed)
        base = task_env.unwrapped
        _, extrinsics = base.camera_params()
        gt = base.ground_truth().transformed(extrinsics)
        rots += [p.pose[:3, :3] for p in gt.parts]
        # wider joint states than the task starts with: drawers slide, lids open up to 120 deg
        if gt.category == "laptop":
            base_r = gt.parts[0].pose[:3, :3]
            for th in np.radians([0.0, 90.0, 120.0]):
                rots.append(base_r @ Rotation.from_rotvec([0.0, -th, 0.0]).as_matrix())
    middle = Rotation.from_matrix(np.stack(rots)).as_euler(EULER)[:, 1]
    assert np.degrees(np.pi / 2 - np.abs(middle).max()) > 30.0


def test_round_trip_error_is_bounded_by_the_bins() -> None:
    tok = PoseTokenizer()
    rng = np.random.default_rng(1)
    rots = _task_like_rotations(500, rng).reshape(-1, 2, 3, 3)
    trans = rng.uniform(-0.45, 0.45, size=(rots.shape[0], 2, 3))
    tokens = tok.encode(rots, trans)
    assert tokens.shape == (rots.shape[0], 12) and tokens.min() >= 0 and tokens.max() < tok.bins
    r2, t2 = tok.decode(tokens)
    rot_err = max(rotation_error_deg(a, b) for a, b in zip(r2.reshape(-1, 3, 3), rots.reshape(-1, 3, 3), strict=True))
    assert rot_err < 1.0  # half a 1-degree bin on each of three angles, composed
    assert np.abs(t2 - trans).max() <= tok.trans_range / tok.bins + 1e-9


def test_refined_decoding_beats_bin_centres_and_wraps() -> None:
    tok = PoseTokenizer()
    # a periodic angle near +-pi: probability split across bins 0 and K-1 must decode near pi
    probs = np.zeros((6, tok.bins))
    probs[:, 0] = 0.5
    probs[:, -1] = 0.5
    probs[1] = 0
    probs[1, 180] = 1.0
    probs[3:] = 0
    probs[3:, 180] = 0.25
    probs[3:, 181] = 0.75
    rot, trans = tok.decode_probs(probs[None])
    euler = Rotation.from_matrix(rot.reshape(3, 3)).as_euler(EULER)
    assert abs(abs(euler[0]) - np.pi) < 1e-6
    expected = tok.centres(3)[180] * 0.25 + tok.centres(3)[181] * 0.75
    np.testing.assert_allclose(trans.reshape(3), expected, atol=1e-9)


def test_soft_labels_are_circular_for_periodic_slots() -> None:
    tok = PoseTokenizer()
    labels = tok.soft_labels(torch.tensor([[0, 0, 0, 0, 0, 0]]))
    assert torch.allclose(labels.sum(-1), torch.ones(1, 6))
    assert labels[0, 0, -1] > 0.1 and labels[0, 2, -1] > 0.1  # periodic: bin K-1 neighbours bin 0
    assert labels[0, 1, -1] < 1e-6 and labels[0, 3, -1] < 1e-6  # bounded: it does not
