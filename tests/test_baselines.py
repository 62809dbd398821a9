"""predictor.evaluation.baselines against hand-computed values."""
from __future__ import annotations

import numpy as np
import pytest

from predictor.evaluation.baselines import constant_velocity, linear_fit


def test_constant_velocity_repeats_last_displacement():
    obs = np.array([[[5.0, 5.0], [-3.0, 2.0], [0.0, 0.0], [1.0, 2.0]]])  # only the last step (1, 2) matters
    pred = constant_velocity(obs, pred_len=3)
    np.testing.assert_allclose(pred, [[[2.0, 4.0], [3.0, 6.0], [4.0, 8.0]]])


def test_constant_velocity_default_shape_and_dtype():
    obs = np.random.default_rng(0).normal(size=(5, 8, 2)).astype(np.float32)
    pred = constant_velocity(obs)
    assert pred.shape == (5, 12, 2) and pred.dtype == np.float32
    np.testing.assert_allclose(pred[:, -1], obs[:, -1] + 12 * (obs[:, -1] - obs[:, -2]), rtol=1e-5)


def test_linear_fit_by_hand():
    # x = [0, 1, 5] at t = 0, 1, 2: mean 2, slope ((-1)(-2) + 0 + (1)(3)) / 2 = 2.5 -> x(3) = 7, x(4) = 9.5
    obs = np.array([[[0.0, 1.0], [1.0, 1.0], [5.0, 1.0]]])
    np.testing.assert_allclose(linear_fit(obs, pred_len=2), [[[7.0, 1.0], [9.5, 1.0]]])


def test_linear_fit_is_exact_on_lines():
    rng = np.random.default_rng(1)
    start, velocity = rng.normal(size=(4, 1, 2)), rng.normal(size=(4, 1, 2))
    t = np.arange(20.0)[None, :, None]
    line = start + velocity * t
    np.testing.assert_allclose(linear_fit(line[:, :8]), line[:, 8:], atol=1e-10)
    np.testing.assert_allclose(constant_velocity(line[:, :8]), line[:, 8:], atol=1e-10)


@pytest.mark.parametrize("fn", [constant_velocity, linear_fit])
def test_bad_input_shapes(fn):
    with pytest.raises(ValueError, match=r"\(N, obs_len >= 2, 2\)"):
        fn(np.zeros((3, 1, 2)))
    with pytest.raises(ValueError, match=r"\(N, obs_len >= 2, 2\)"):
        fn(np.zeros((8, 2)))
    with pytest.raises(ValueError, match="pred_len"):
        fn(np.zeros((3, 8, 2)), pred_len=0)
