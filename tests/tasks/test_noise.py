"""Depth-noise presets (tasks.noise)."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.errors import TaskError
from tasks.noise import PRESETS, DepthNoise, NoiseError, make_depth_noise

pytestmark = pytest.mark.unit


def test_unknown_preset_names_the_choices() -> None:
    with pytest.raises(NoiseError, match=r"unknown depth noise 'terrible'; choose one of \['none', 'realistic'\]"):
        make_depth_noise("terrible")
    assert issubclass(NoiseError, TaskError)
    assert set(PRESETS) == {"none", "realistic"}


def test_realistic_noise_is_seeded_and_bounded() -> None:
    noise = make_depth_noise("realistic")
    depth = np.full((40, 50), 0.8, np.float32)
    depth[:, 25:] = 1.2
    depth[:5] = 0.0
    a = noise.apply(depth, np.random.default_rng(1))
    b = noise.apply(depth, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.float32 and np.all(a[:5] == 0)
    valid = (a > 0) & (depth > 0)
    assert np.abs(a[valid] - depth[valid]).max() < 0.03
    assert (a[5:, 24:26] == 0).mean() > 0.2  # edge dropout
    assert not np.array_equal(a, noise.apply(depth, np.random.default_rng(2)))


def test_no_noise_is_an_exact_copy() -> None:
    depth = np.random.default_rng(0).uniform(0.3, 2.0, (8, 9)).astype(np.float32)
    rng = np.random.default_rng(0)
    out = make_depth_noise("none").apply(depth, rng)
    np.testing.assert_array_equal(out, depth)
    assert out is not depth
    assert rng.random() == np.random.default_rng(0).random()  # draws nothing


def test_the_depth_noise_grows_with_the_square_of_depth() -> None:
    """A structured-light camera's depth error grows as z^2 (the disparity error is constant):
    twice as far, four times the noise, for the model's Gaussian term and for the preset."""
    gaussian = DepthNoise("gaussian", sigma_at_1m=0.004)
    for model, at_1m in ((gaussian, 0.004), (make_depth_noise("realistic"), None)):
        spread = {}
        for z in (0.5, 1.0, 2.0):
            depth = np.full((200, 200), z, np.float32)
            out = model.apply(depth, np.random.default_rng(7))
            valid = out > 0
            spread[z] = float(np.std(out[valid] - depth[valid]))
        if at_1m is not None:
            assert spread[1.0] == pytest.approx(at_1m, rel=0.03)
        assert spread[2.0] / spread[1.0] == pytest.approx(4.0, rel=0.1), (model.name, spread)
        assert spread[1.0] / spread[0.5] == pytest.approx(4.0, rel=0.15), (model.name, spread)


def test_the_gaussian_depth_noise_is_unbiased() -> None:
    """The sensor's depth noise scatters around the true depth: no offset, at any depth."""
    model = DepthNoise("gaussian", sigma_at_1m=0.004)
    for z in (0.5, 1.0, 2.0):
        depth = np.full((200, 200), z, np.float32)
        error = model.apply(depth, np.random.default_rng(3)) - depth
        sigma = 0.004 * z**2
        assert abs(float(error.mean())) < 0.05 * sigma, (z, float(error.mean()))


def test_realistic_depth_lies_on_the_matchers_disparity_steps() -> None:
    """Quantised to 1/8-pixel disparity: every depth the preset gives is focal*baseline over a whole
    number of disparity steps."""
    noise = make_depth_noise("realistic")
    depth = np.random.default_rng(0).uniform(0.4, 2.5, (60, 60)).astype(np.float32)
    out = noise.apply(depth, np.random.default_rng(5)).astype(np.float64)
    valid = out > 0
    steps = noise.focal_baseline / out[valid] / noise.disparity_step
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)


def test_far_depth_is_quantised_and_beyond_the_matchers_range_is_missing() -> None:
    """Far away one disparity step spans metres: 15 m reads as focal*baseline over the nearest
    whole number of steps (6 steps: 15.33 m); past the depth whose disparity rounds to no step at
    all the matcher finds nothing and the pixel is missing (0), never a number."""
    stereo = DepthNoise("stereo", disparity_step=0.125)  # quantisation alone, no noise or dropout
    depth = np.array([[1.0, 15.0, 500.0, 0.0]], np.float32)
    out = stereo.apply(depth, np.random.default_rng(0))
    fb = stereo.focal_baseline
    np.testing.assert_allclose(out, [[fb / (92 * 0.125), fb / (6 * 0.125), 0.0, 0.0]], rtol=1e-6)


def test_edge_dropout_takes_both_sides_of_a_discontinuity_and_nothing_else() -> None:
    """A depth step drops the pixels on both sides of it, across columns and across rows alike;
    pixels away from any step keep their depth."""
    edges = DepthNoise("edges", edge_dropout=1.0)
    depth = np.full((10, 12), 1.0, np.float32)
    depth[:, 6:] = 1.5  # a step between columns 5 and 6
    out = edges.apply(depth, np.random.default_rng(0))
    dropped = out == 0
    assert dropped[:, 5:7].all() and not dropped[:, :5].any() and not dropped[:, 7:].any()
    out_t = edges.apply(np.ascontiguousarray(depth.T), np.random.default_rng(0))
    np.testing.assert_array_equal(out_t == 0, dropped.T)


def test_random_dropout_is_scattered_pixels_at_the_presets_rate() -> None:
    """On a flat wall (no discontinuity) the realistic preset misses about 0.2 % of the pixels, each
    on its own: not the whole image at once, not the edge dropout's half."""
    noise = make_depth_noise("realistic")
    depth = np.full((200, 200), 1.0, np.float32)
    for seed in range(3):
        missing = float((noise.apply(depth, np.random.default_rng(seed)) == 0).mean())
        assert 0.001 < missing < 0.004, (seed, missing)
