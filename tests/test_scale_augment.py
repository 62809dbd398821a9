"""train.scale_augment (predictor.training.loop.scale_windows): whole windows scaled, within the bounds."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.model.network import PairIndex
from predictor.training.config import TrainConfig
from predictor.training.loop import scale_windows


def test_each_window_is_scaled_by_one_factor_within_the_bounds():
    pairs = PairIndex.from_sizes([3, 1, 4, 2] * 50)
    x = torch.rand(pairs.n_peds, 20, 2, dtype=torch.float64) + 0.5
    y = scale_windows(x, pairs, np.random.default_rng(0), 1.5)
    ratio = y / x
    factor = ratio[:, 0, 0]
    assert torch.allclose(ratio, factor[:, None, None].expand_as(ratio))  # every frame and axis alike
    for w in range(pairs.n_windows):
        rows = slice(int(pairs.offsets[w]), int(pairs.offsets[w + 1]))
        assert torch.allclose(factor[rows], factor[rows][0].expand_as(factor[rows]))  # one factor per window
    assert float(factor.min()) >= 1 / 1.5 - 1e-12 and float(factor.max()) <= 1.5 + 1e-12
    window_factor = factor[pairs.offsets[:-1]]
    assert 0.8 < float(torch.log(window_factor).std()) / (np.log(1.5) / np.sqrt(3)) < 1.2  # log-uniform spread


def test_the_draws_are_a_function_of_the_seed():
    pairs = PairIndex.from_sizes([2, 2])
    x = torch.ones(4, 20, 2)
    a = scale_windows(x, pairs, np.random.default_rng([7, 0, 3]), 2.0)
    b = scale_windows(x, pairs, np.random.default_rng([7, 0, 3]), 2.0)
    assert torch.equal(a, b)


@pytest.mark.parametrize("value", [0.9, 4.5, True, "1.5"])
def test_bad_values_are_refused(value):
    with pytest.raises(ValueError, match="train.scale_augment"):
        TrainConfig(scale_augment=value, loss="rollout")


def test_it_needs_the_rollout_loss():
    with pytest.raises(ValueError, match="train.loss=rollout"):
        TrainConfig(scale_augment=1.5)
