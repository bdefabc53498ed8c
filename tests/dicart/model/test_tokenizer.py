"""The pose tokenizer against closed-form binning, brute-force soft labels and a brute-force
local expectation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from dicart.model.tokenizer import EULER, PERIODIC, TOKENS_PER_PART, PoseTokenizer
from harness.metrics import rotation_error_deg

pytestmark = pytest.mark.unit


def _task_like_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """Camera-frame part rotations as the tasks make them: a camera pitched down 25-60 degrees
    looking at an upright object of any yaw, and lids opened 0-75 degrees about -y."""
    pitch = Rotation.from_euler("x", (-np.pi / 2 - rng.uniform(np.radians(25), np.radians(60), n))[:, None])
    yaw = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi, n)[:, None])
    lid = Rotation.from_rotvec(np.outer(-rng.uniform(0, np.radians(75), n), [0, 1, 0]))
    return np.concatenate([(pitch * yaw).as_matrix(), (pitch * yaw * lid).as_matrix()])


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


@pytest.mark.parametrize("bins", [360, 36])
def test_the_middle_angle_is_binned_over_half_a_turn_and_the_others_over_a_full_one(bins: int) -> None:
    """Angles at bin centres land in the bin a closed-form uniform binning gives: the middle
    angle over [-pi/2, pi/2] (bin width pi / K), the periodic ones over [-pi, pi) (2 pi / K)."""
    tok = PoseTokenizer(bins=bins)
    ks = np.array([0, 1, bins // 3, bins // 2, bins - 2, bins - 1])
    middle = -np.pi / 2 + (ks + 0.5) * np.pi / bins
    outer = -np.pi + (ks + 0.5) * 2 * np.pi / bins
    for k, beta in zip(ks, middle, strict=True):
        rot = Rotation.from_euler(EULER, [0.3, beta, -0.2]).as_matrix()
        token = tok.encode(rot[None], np.zeros((1, 3)))[1]
        assert token == k, (k, beta)
    for k, a in zip(ks, outer, strict=True):
        rot = Rotation.from_euler(EULER, [a, 0.1, a]).as_matrix()
        tokens = tok.encode(rot[None], np.zeros((1, 3)))
        assert tokens[0] == k and tokens[2] == k, (k, a)
    np.testing.assert_allclose(
        tok.centres(1)[[0, -1]], [-np.pi / 2 + np.pi / (2 * bins), np.pi / 2 - np.pi / (2 * bins)]
    )
    np.testing.assert_allclose(tok.centres(0)[[0, -1]], [-np.pi + np.pi / bins, np.pi - np.pi / bins])


def test_values_past_a_bounded_range_take_its_end_bins_and_periodic_angles_wrap() -> None:
    tok = PoseTokenizer(bins=36, trans_range=0.5)
    tokens = tok.encode(np.eye(3)[None], np.array([[0.7, -0.9, 0.5]]))
    assert tokens[3:].tolist() == [35, 0, 35]
    # yaw of exactly +pi is the periodic neighbour of -pi: bin 0
    rot = Rotation.from_euler(EULER, [np.pi, 0.0, 0.0]).as_matrix()
    assert tok.encode(rot[None], np.zeros((1, 3)))[0] in (0, 35)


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


def _local_expectation(p: np.ndarray, centres: np.ndarray, window: int) -> float:
    """Brute force: the mean bin centre over the existing bins within ``window`` of the mode."""
    k = int(np.argmax(p))
    idx = [i for i in range(k - window, k + window + 1) if 0 <= i < len(p)]
    return float(sum(p[i] * centres[i] for i in idx) / sum(p[i] for i in idx))


def test_the_refinement_window_never_reads_past_the_last_bin() -> None:
    """Distributions peaked at the first, a middle and the last bin of the bounded slots decode
    to the local expectation over the bins that exist (the window is cut, not padded with the
    end bin nor wrapped)."""
    tok = PoseTokenizer(bins=40)
    rng = np.random.default_rng(3)
    for mode in (0, 1, 17, 38, 39):
        probs = rng.dirichlet(np.full(tok.bins, 0.2), size=TOKENS_PER_PART)  # (6, K)
        for s in range(TOKENS_PER_PART):
            probs[s, mode] += 3.0  # the mode
            probs[s, (mode + 1) % tok.bins] += 1.0
            probs[s, (mode - 2) % tok.bins] += 0.7
            probs[s] /= probs[s].sum()
        rot, trans = tok.decode_probs(probs[None], window=4)
        for s in (3, 4, 5):
            assert trans[0, 0, s - 3] == pytest.approx(_local_expectation(probs[s], tok.centres(s), 4), abs=1e-12), mode
        beta = Rotation.from_matrix(rot[0, 0]).as_euler(EULER)[1]
        assert beta == pytest.approx(_local_expectation(probs[1], tok.centres(1), 4), abs=1e-9), mode


def _gaussian_labels(token: int, bins: int, sigma: float, periodic: bool) -> np.ndarray:
    """Brute force: a Gaussian of ``sigma`` bins around ``token``, circular or not, normalised."""
    d = np.array([abs(k - token) for k in range(bins)], dtype=np.float64)
    if periodic:
        d = np.minimum(d, bins - d)
    w = np.exp(-0.5 * (d / sigma) ** 2)
    return w / w.sum()


def test_soft_labels_are_the_circular_or_linear_gaussian_around_the_true_bin() -> None:
    tok = PoseTokenizer(bins=12)
    sigma = 2.0
    for true in (0, 1, 5, 10, 11):
        tokens = torch.full((2, 12), true)  # two parts, every slot at bin ``true``
        labels = tok.soft_labels(tokens, sigma).numpy()
        assert labels.shape == (2, 12, 12)
        for pos in range(12):
            slot = pos % TOKENS_PER_PART
            want = _gaussian_labels(true, 12, sigma, PERIODIC[slot])
            np.testing.assert_allclose(labels[1, pos], want, rtol=1e-5, atol=1e-7)
            if PERIODIC[slot]:  # symmetric about the true bin, around the wrap as well
                for d in range(1, 6):
                    assert labels[1, pos, (true + d) % 12] == pytest.approx(labels[1, pos, (true - d) % 12], rel=1e-6)
    # the wrap only for the periodic slots 0 and 2: at bin 0, bin K-1 is a neighbour there only
    labels = tok.soft_labels(torch.zeros(1, 6, dtype=torch.int64), sigma)[0]
    assert labels[0, -1] == pytest.approx(labels[0, 1].item()) and labels[2, -1] == pytest.approx(labels[2, 1].item())
    for slot in (1, 3, 4, 5):
        assert labels[slot, -1] < 1e-5 < labels[slot, 1]


def test_soft_labels_are_circular_for_periodic_slots() -> None:
    tok = PoseTokenizer()
    labels = tok.soft_labels(torch.tensor([[0, 0, 0, 0, 0, 0]]))
    assert torch.allclose(labels.sum(-1), torch.ones(1, 6))
    assert labels[0, 0, -1] > 0.1 and labels[0, 2, -1] > 0.1  # periodic: bin K-1 neighbours bin 0
    assert labels[0, 1, -1] < 1e-6 and labels[0, 3, -1] < 1e-6  # bounded: it does not


def test_yaw_and_roll_of_plus_pi_take_bin_0_like_minus_pi() -> None:
    """[-pi, pi) is periodic: a half turn about z (yaw) or x (roll), which scipy reports as +pi,
    falls in bin 0 with -pi, not in the last bin."""
    tok = PoseTokenizer(bins=36)
    half_turn_z, half_turn_x = np.diag([-1.0, -1.0, 1.0]), np.diag([1.0, -1.0, -1.0])
    np.testing.assert_allclose(Rotation.from_matrix(half_turn_z).as_euler(EULER)[0], np.pi)  # the case at hand
    assert tok.encode(half_turn_z[None], np.zeros((1, 3)))[[0, 1, 2]].tolist() == [0, 18, 18]
    assert tok.encode(half_turn_x[None], np.zeros((1, 3)))[[0, 1, 2]].tolist() == [18, 18, 0]
    just_below = Rotation.from_euler(EULER, [np.pi - 1e-6, 0.0, np.pi - 1e-6]).as_matrix()
    assert tok.encode(just_below[None], np.zeros((1, 3)))[[0, 2]].tolist() == [35, 35]


def _refined_value(p: np.ndarray, slot: int, tok: PoseTokenizer, window: int) -> float:
    """Brute force of a token's refined value: the circular mean of a periodic angle, the local
    expectation otherwise."""
    c = tok.centres(slot)
    if PERIODIC[slot]:
        return float(
            np.arctan2(sum(p[i] * np.sin(c[i]) for i in range(len(p))), sum(p[i] * np.cos(c[i]) for i in range(len(p))))
        )
    return _local_expectation(p, c, window)


@pytest.mark.parametrize("batch", [(), (3,), (2, 3)])
def test_refined_decoding_of_every_token_of_a_batch_of_two_part_objects(batch: tuple[int, ...]) -> None:
    """Every token of any batch shape decodes to its own circular mean or local expectation
    (default window: 4 bins)."""
    tok = PoseTokenizer(bins=40)
    rng = np.random.default_rng(8)
    probs = rng.dirichlet(np.full(tok.bins, 0.3), size=(*batch, 2 * TOKENS_PER_PART))  # (..., 12, K)
    rot, trans = tok.decode_probs(probs)
    assert rot.shape == (*batch, 2, 3, 3) and trans.shape == (*batch, 2, 3)
    for index in np.ndindex(*batch, 2):
        p = probs[(*index[:-1], slice(index[-1] * 6, index[-1] * 6 + 6))]  # (6, K) of one part
        values = [_refined_value(p[s], s, tok, 4) for s in range(TOKENS_PER_PART)]
        np.testing.assert_allclose(rot[index], Rotation.from_euler(EULER, values[:3]).as_matrix(), atol=1e-9)
        np.testing.assert_allclose(trans[index], values[3:], atol=1e-12)


def test_the_circular_mean_of_a_symmetric_distribution_is_its_centre_across_the_wrap() -> None:
    tok = PoseTokenizer(bins=36)
    for centre in (0, 2, 17, 35):
        probs = np.zeros((6, tok.bins))
        probs[[1, 3, 4, 5], 18] = 1.0
        for s in (0, 2):
            for d, w in ((0, 0.4), (1, 0.2), (2, 0.07), (5, 0.03)):
                probs[s, (centre + d) % tok.bins] = probs[s, (centre - d) % tok.bins] = w
        rot, _ = tok.decode_probs(probs)
        want = Rotation.from_euler(EULER, [tok.centres(0)[centre], tok.centres(1)[18], tok.centres(2)[centre]])
        assert rotation_error_deg(rot[0], want.as_matrix()) < 1e-6, centre


def test_the_default_refinement_window_is_4_bins() -> None:
    """Mass 5 bins from the mode lies outside the default window, mass 4 bins away inside."""
    tok = PoseTokenizer(bins=40)
    probs = np.zeros((6, tok.bins))
    probs[:, 20] = 0.5
    probs[:, 24] = 0.2
    probs[:, 15] = 0.3
    _, trans = tok.decode_probs(probs)
    c = tok.centres(3)
    np.testing.assert_allclose(trans[0], (0.5 * c[20] + 0.2 * c[24]) / 0.7, atol=1e-12)


@pytest.mark.parametrize("batch", [(), (3,), (2, 3)])
def test_decoding_bin_centres_for_any_batch_shape(batch: tuple[int, ...]) -> None:
    tok = PoseTokenizer(bins=36)
    rng = np.random.default_rng(9)
    tokens = rng.integers(0, tok.bins, size=(*batch, 2 * TOKENS_PER_PART))
    rot, trans = tok.decode(tokens)
    assert rot.shape == (*batch, 2, 3, 3) and trans.shape == (*batch, 2, 3)
    for index in np.ndindex(*batch, 2):
        tk = tokens[(*index[:-1], slice(index[-1] * 6, index[-1] * 6 + 6))]
        values = [tok.centres(s)[tk[s]] for s in range(TOKENS_PER_PART)]
        np.testing.assert_allclose(rot[index], Rotation.from_euler(EULER, values[:3]).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(trans[index], values[3:], atol=1e-12)


def test_the_default_soft_labels_are_a_gaussian_of_one_bin() -> None:
    tok = PoseTokenizer(bins=12)
    labels = tok.soft_labels(torch.tensor([[3, 3, 3, 3, 3, 3]]))[0].numpy()
    for slot in range(TOKENS_PER_PART):
        np.testing.assert_allclose(labels[slot], _gaussian_labels(3, 12, 1.0, PERIODIC[slot]), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("batch", [(), (4,), (2, 3)])
def test_soft_labels_for_any_batch_shape(batch: tuple[int, ...]) -> None:
    """Slots follow the last axis (the token position), whatever the batch axes before it."""
    tok = PoseTokenizer(bins=12)
    tokens = torch.randint(0, 12, (*batch, 12), generator=torch.Generator().manual_seed(10))
    labels = tok.soft_labels(tokens, 1.5).numpy()
    assert labels.shape == (*batch, 12, 12)
    for index in np.ndindex(*batch, 12):
        want = _gaussian_labels(int(tokens[index]), 12, 1.5, PERIODIC[index[-1] % TOKENS_PER_PART])
        np.testing.assert_allclose(labels[index], want, rtol=1e-5, atol=1e-7)


def test_soft_labels_stay_on_the_tokens_device() -> None:
    """Computed where the tokens are (the meta device stands in for a GPU: mixing it with CPU
    tensors fails as a GPU would)."""
    tok = PoseTokenizer(bins=12)
    labels = tok.soft_labels(torch.zeros(2, 12, dtype=torch.int64, device="meta"))
    assert labels.device.type == "meta" and labels.shape == (2, 12, 12)


@pytest.mark.parametrize("mode", [0, 2, 4])
def test_a_refinement_window_wider_than_the_range_is_the_expectation_over_every_bin(mode: int) -> None:
    """A coarse tokenizer (5 bins) and a window of 8: every bin lies within the window, so a
    bounded slot decodes to its distribution's mean bin centre, wherever its mode is."""
    tok = PoseTokenizer(bins=5)
    rng = np.random.default_rng(mode)
    probs = rng.dirichlet(np.ones(tok.bins), size=TOKENS_PER_PART)  # (6, K)
    probs[:, mode] += 2.0
    probs /= probs.sum(-1, keepdims=True)
    rot, trans = tok.decode_probs(probs, window=8)
    np.testing.assert_allclose(trans[0], [probs[s] @ tok.centres(s) for s in (3, 4, 5)], atol=1e-12)
    beta = Rotation.from_matrix(rot[0]).as_euler(EULER)[1]
    assert beta == pytest.approx(float(probs[1] @ tok.centres(1)), abs=1e-9)
