"""The input filter for hand-clicked tracks: the noise test, the line, the gate (its no-future proof: test_leakage)."""
from __future__ import annotations

import numpy as np
import pytest

from predictor.data.eth_ucy import DataConfig, load_split
from predictor.model.denoise import denoise_observed, lag_one_correlation, line_through_last
from predictor.model.network import ModelConfig

OBS = 8


def test_white_position_noise_anticorrelates_and_smooth_motion_does_not():
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.05, size=(2000, OBS, 2))
    one_scene = np.array([0, 2000])
    assert lag_one_correlation(noise, one_scene)[0] == pytest.approx(-2 / 3, abs=0.03)  # theory: -4/6
    t = np.arange(OBS, dtype=float)
    turning = np.stack([np.cos(0.2 * t), np.sin(0.2 * t)], axis=-1)[None].repeat(3, axis=0)
    assert lag_one_correlation(turning, np.array([0, 3]))[0] > 0.9
    straight = np.stack([t, 0 * t], axis=-1)[None]
    assert lag_one_correlation(straight, np.array([0, 1]))[0] == 0.0  # no second differences at all


def test_line_through_last_matches_polyfit_and_keeps_lines():
    rng = np.random.default_rng(1)
    tracks = rng.normal(size=(4, OBS, 2))
    out = line_through_last(tracks, 5)
    np.testing.assert_array_equal(out[:, :3], tracks[:, :3])
    t = np.arange(5.0)
    for n in range(4):
        for d in range(2):
            reference = np.polyval(np.polyfit(t, tracks[n, 3:, d], 1), t)
            np.testing.assert_allclose(out[n, 3:, d], reference, atol=1e-12)
    line = np.stack([np.arange(OBS) * 0.5, np.arange(OBS) * -0.2], axis=-1)[None]
    np.testing.assert_allclose(line_through_last(line, 5), line, atol=1e-12)


def test_gate_is_per_scene():
    rng = np.random.default_rng(2)
    t = np.arange(OBS, dtype=float)
    smooth = np.stack([np.cos(0.2 * t), np.sin(0.2 * t)], axis=-1)[None].repeat(3, axis=0) * [[[1.0, 1.0]]]
    noisy = np.stack([t * 0.4, 0 * t], axis=-1)[None] + rng.normal(0, 0.05, size=(3, OBS, 2))
    observed = np.concatenate([smooth, noisy]).astype(np.float32)
    starts = np.array([0, 3, 6])
    out = denoise_observed(observed, starts, 5)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out[:3], observed[:3])  # the smooth scene stays as recorded
    np.testing.assert_allclose(out[3:], line_through_last(observed[3:], 5), atol=1e-6)
    assert denoise_observed(observed, starts, 0) is observed


def test_config_refuses_a_one_point_line():
    with pytest.raises(ValueError, match="predictor.denoise_last must be 0 .* got 1"):
        ModelConfig(denoise_last=1)
    with pytest.raises(ValueError, match="denoise_last"):
        ModelConfig(denoise_last=-2)


def test_hand_clicked_scenes_are_told_from_splines():
    """BIWI's validation parts fire the gate in most windows, UCY's almost never (the sign test, no threshold)."""
    windows = load_split(DataConfig(fold="eth"), "val")
    noisy = lag_one_correlation(windows.observed(), windows.window_start) < 0
    biwi = np.char.startswith(windows.file_stem.astype(str), "biwi")
    assert noisy[biwi].mean() > 0.75 and noisy[~biwi].mean() < 0.05
