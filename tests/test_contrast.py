"""Social-NCE (predictor.model.contrast): the loss against an independent computation, and what it trains."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from predictor.model.contrast import ContrastHeads, ring_offsets, social_nce_loss
from predictor.model.improved import rollout_loss
from predictor.model.network import ModelConfig, PairIndex, SocialLSTM


def reference_loss(heads, hidden, to_world, last, truth, sizes, temperature, radius, ring, reach):
    """The InfoNCE of every (walker, step) with a negative, one walker and step at a time."""
    q = heads.queries(hidden)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    losses = []
    for w in range(len(sizes)):
        for i in range(offsets[w], offsets[w + 1]):
            for k in range(truth.shape[1]):
                def key(world_xy):
                    local = to_world[i].T @ (world_xy - last[i])
                    return heads.keys(local[None], torch.tensor([(k + 1) / truth.shape[1]]))[0]
                negatives = [truth[j, k] + d for j in range(offsets[w], offsets[w + 1]) if j != i
                             and torch.linalg.vector_norm(truth[j, k] - truth[i, k]) <= reach
                             for d in ring_offsets(ring, radius, torch.float64, torch.device("cpu"))]
                if not negatives:
                    continue
                logits = torch.stack([q[i] @ key(truth[i, k])] + [q[i] @ key(p) for p in negatives]) / temperature
                losses.append(torch.logsumexp(logits, 0) - logits[0])
    return torch.stack(losses).mean()


def test_the_loss_equals_a_walker_by_walker_computation():
    torch.manual_seed(0)
    heads = ContrastHeads(6, 4, width=8).double()
    sizes = [3, 1, 2]
    n = sum(sizes)
    hidden = torch.randn(n, 6, dtype=torch.float64)
    angle = torch.rand(n, dtype=torch.float64) * 2 * math.pi
    to_world = torch.stack((torch.stack((angle.cos(), -angle.sin()), -1), torch.stack((angle.sin(), angle.cos()), -1)),
                           -2)
    last = torch.randn(n, 2, dtype=torch.float64)
    truth = last[:, None] + torch.randn(n, 5, 2, dtype=torch.float64).cumsum(1) * 0.5
    got = social_nce_loss(heads, hidden, to_world, last, truth, PairIndex.from_sizes(sizes), 0.1, 0.2, 8, 2.0)
    want = reference_loss(heads, hidden, to_world, last, truth, sizes, 0.1, 0.2, 8, 2.0)
    assert torch.allclose(got, want)


def test_no_neighbour_gives_zero_with_a_graph():
    heads = ContrastHeads(4, 3)
    hidden = torch.randn(2, 4, requires_grad=True)
    loss = social_nce_loss(heads, hidden, torch.eye(2).expand(2, 2, 2), torch.zeros(2, 2), torch.zeros(2, 3, 2),
                           PairIndex.from_sizes([1, 1]))
    assert float(loss) == 0.0
    loss.backward()  # a graph without a pair still backpropagates


def test_the_rollout_loss_adds_the_term_and_trains_the_heads():
    torch.manual_seed(0)
    model = SocialLSTM(ModelConfig(fusion="none", frame="local", cv_residual=True, contrast_dim=8)).double().eval()
    # eval(): no dropout, so the two calls below see the same network
    sizes = [3, 2]
    pos = (torch.randn(5, 20, 2, dtype=torch.float64) * 0.1).cumsum(1) + torch.arange(5)[:, None, None] * 0.7
    pairs = PairIndex.from_sizes(sizes)
    plain, parts0 = rollout_loss(model, pos, pairs, None, 8, 12, 0.4)
    loss, parts = rollout_loss(model, pos, pairs, None, 8, 12, 0.4, contrast_weight=0.5)
    assert "contrast" not in parts0 and parts["contrast"] > 0
    assert float(loss) == pytest.approx(float(plain) + 0.5 * parts["contrast"], rel=1e-9)
    loss.backward()
    assert model.contrast.query[0].weight.grad.abs().sum() > 0 and model.contrast.key[0].weight.grad.abs().sum() > 0


def test_heads_are_needed_and_only_for_the_local_frame():
    model = SocialLSTM(ModelConfig(fusion="none", frame="local", cv_residual=True))
    pos = torch.randn(2, 20, 2)
    with pytest.raises(ValueError, match="contrast_dim"):
        rollout_loss(model, pos, PairIndex.from_sizes([2]), None, 8, 12, 0.4, contrast_weight=1.0)
    with pytest.raises(ValueError, match="contrast_dim"):
        ModelConfig(contrast_dim=8)  # the paper's world frame
