"""train.jitter_augment (predictor.training.jitter): annotation noise on the observed frames only, per window."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.model.network import PairIndex
from predictor.training.config import TrainConfig
from predictor.training.jitter import jitter_windows

OBS = 8


def straight_walkers(sizes: list[int], seed: int = 0) -> tuple[torch.Tensor, PairIndex]:
    rng = np.random.default_rng(seed)
    n = sum(sizes)
    start, velocity = rng.uniform(-10, 10, (n, 1, 2)), rng.normal(0, 0.5, (n, 1, 2))
    return torch.as_tensor(start + velocity * 0.4 * np.arange(20)[None, :, None]), PairIndex.from_sizes(sizes)


def test_zero_probability_or_zero_noise_leaves_the_batch_as_it_is():
    x, pairs = straight_walkers([3, 2])
    for probability, std in ((0.0, 0.03), (1.0, 0.0)):
        out, n = jitter_windows(x, pairs, np.random.default_rng(0), probability, std, OBS)
        assert out is x and n == 0


def test_only_the_observed_frames_of_the_chosen_windows_move():
    x, pairs = straight_walkers([3, 2, 4, 1, 5, 2])
    out, n = jitter_windows(x, pairs, np.random.default_rng(3), 0.5, 0.03, OBS)
    assert torch.equal(out[:, OBS:], x[:, OBS:])  # the targets are never touched
    moved = (out - x)[:, :OBS].abs().amax(dim=(1, 2)) > 0
    window_moved = [bool(moved[a:b].any()) for a, b in zip(pairs.offsets[:-1].tolist(), pairs.offsets[1:].tolist())]
    for (a, b), any_moved in zip(zip(pairs.offsets[:-1].tolist(), pairs.offsets[1:].tolist()), window_moved):
        assert bool(moved[a:b].all()) == any_moved  # a window is jittered as a whole, every walker of it
    assert sum(window_moved) == n and 0 < n < pairs.n_windows
    assert torch.equal(x, straight_walkers([3, 2, 4, 1, 5, 2])[0])  # the input is not modified in place


def test_the_noise_has_the_drawn_spread():
    """Probability 1, std uniform on [0, s] per window: the noise's mean square is E[std^2] = s^2 / 3, and each
    window's own spread is at most s (reference values from the distribution, not from the code)."""
    sizes = [6] * 400
    x, pairs = straight_walkers(sizes)
    s = 0.03
    out, n = jitter_windows(x, pairs, np.random.default_rng(1), 1.0, s, OBS)
    noise = (out - x)[:, :OBS].numpy()
    assert n == len(sizes)
    assert abs(np.sqrt(np.mean(noise**2)) / (s / np.sqrt(3.0)) - 1.0) < 0.05
    per_window = noise.reshape(len(sizes), -1).std(axis=1)
    assert per_window.max() < 1.3 * s and abs(noise.mean()) < 1e-3


def test_one_level_when_min_equals_max():
    """min_std = max_std: every jittered window has that spread (up to sampling), not a spread down to 0."""
    sizes = [8] * 300
    x, pairs = straight_walkers(sizes)
    out, n = jitter_windows(x, pairs, np.random.default_rng(2), 1.0, 0.015, OBS, min_std=0.015)
    per_window = (out - x)[:, :OBS].numpy().reshape(len(sizes), -1).std(axis=1)
    assert n == len(sizes) and abs(np.median(per_window) / 0.015 - 1.0) < 0.05
    assert per_window.min() > 0.6 * 0.015  # 128 draws per window: none looks clean


def test_the_jitter_is_a_function_of_the_seed():
    x, pairs = straight_walkers([2, 2, 3, 1])
    a = jitter_windows(x, pairs, np.random.default_rng([1, 0, 5]), 0.5, 0.03, OBS)
    b = jitter_windows(x, pairs, np.random.default_rng([1, 0, 5]), 0.5, 0.03, OBS)
    c = jitter_windows(x, pairs, np.random.default_rng([2, 0, 5]), 0.5, 0.03, OBS)
    assert torch.equal(a[0], b[0]) and not torch.equal(a[0], c[0])


@pytest.mark.parametrize("key,value", [("jitter_augment", 1.5), ("jitter_augment", -0.1), ("jitter_augment", True),
                                       ("jitter_max_std", -0.01), ("jitter_max_std", "0.03"), ("jitter_max_std", 2.0),
                                       ("jitter_min_std", -0.01), ("jitter_min_std", 0.05)])
def test_bad_values_are_refused_by_key(key, value):
    with pytest.raises(ValueError, match=f"train.{key}"):
        TrainConfig(**{key: value}, loss="rollout")


def test_it_needs_the_rollout_loss():
    with pytest.raises(ValueError, match="train.loss=rollout"):
        TrainConfig(jitter_augment=0.5)


def test_training_with_jitter_runs_counts_it_and_is_seeded(tmp_path):
    """The loop jitters training batches (after the overlay), records how many windows per epoch, and the same
    seed gives the same run."""
    from _stage2_synth import train_tiny_crowd_models

    runs = train_tiny_crowd_models(tmp_path, overlay_augment=1.0, overlay_clearance=0.0, jitter_augment=1.0)
    assert all(h["jittered"] == 4 for h in runs[0])  # 8 windows, overlaid into 4, each jittered
    assert all(np.isfinite(h["train_loss"]) for h in runs[0])
    assert [h["train_loss"] for h in runs[0]] == [h["train_loss"] for h in runs[1]]
    assert [h["val_ade"] for h in runs[0]] == [h["val_ade"] for h in runs[1]]
