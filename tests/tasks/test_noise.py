"""Depth-noise presets (tasks.noise)."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.errors import TaskError
from tasks.noise import PRESETS, NoiseError, make_depth_noise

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
    from tasks.noise import DepthNoise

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
