"""predictor.pooling: the social grid's cells sum (Social-LSTM) or average their neighbours' values."""

from __future__ import annotations

import pytest
import torch

from predictor.model.network import ModelConfig, PairIndex, SocialLSTM, pool


def test_mean_pooling_is_the_per_cell_mean_and_sum_the_sum():
    values = torch.tensor([[1.0, 2.0], [3.0, 4.0], [10.0, 0.0], [5.0, 5.0]])
    index = torch.tensor([0, 0, 3, 5])  # rows 0-1 into (target 0, cell 0); row 2 (0, 3); row 3 (target 1, cell 1)
    cfg_sum, cfg_mean = ModelConfig(grid_size=2), ModelConfig(grid_size=2, pooling="mean")
    got_sum, got_mean = pool(values, index, 2, cfg_sum), pool(values, index, 2, cfg_mean)
    assert got_sum.shape == got_mean.shape == (2, 4 * 2)
    assert got_sum[0, :2].tolist() == [4.0, 6.0] and got_mean[0, :2].tolist() == [2.0, 3.0]
    assert got_mean[0, 6:].tolist() == [10.0, 0.0] and got_mean[1, 2:4].tolist() == [5.0, 5.0]
    assert got_mean[0, 2:6].abs().sum() == 0  # empty cells stay 0


def _target_step(model: SocialLSTM, neighbours: int) -> torch.Tensor:
    """The first pedestrian's output after one step with ``neighbours`` identical neighbours 1 m ahead of it."""
    n = neighbours + 1
    positions = torch.zeros(n, 2)
    positions[1:, 0] = 1.0
    pairs = PairIndex.from_sizes([n])
    disp = torch.full((n, 2), 0.1)
    state = (torch.ones(n, model.config.hidden_dim) * 0.3, torch.zeros(n, model.config.hidden_dim))
    out, _ = model.step(disp, positions, state, pairs)
    return out[0]


def test_a_crowd_of_identical_neighbours_counts_once_with_mean_pooling():
    torch.manual_seed(0)
    mean = SocialLSTM(ModelConfig(fusion="none", pooling="mean")).eval()
    summed = SocialLSTM(ModelConfig(fusion="none")).eval()
    summed.load_state_dict(mean.state_dict())
    with torch.no_grad():
        assert torch.allclose(_target_step(mean, 1), _target_step(mean, 6), atol=1e-6)
        assert not torch.allclose(_target_step(summed, 1), _target_step(summed, 6), atol=1e-3)


def test_a_bad_pooling_is_refused():
    with pytest.raises(ValueError, match="predictor.pooling"):
        ModelConfig(pooling="max")
