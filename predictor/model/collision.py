"""A differentiable collision term for the rollout loss: predictions that walk into each other are penalised.

Why: the rollout predicts every pedestrian of a window together, each one's steps fed back, so a pair that the
model walks through each other is visible in its own output. TrajNet++'s Col-I (:func:`metrics.collisions`)
counts a trajectory whose prediction comes within ``2 x COLLISION_RADIUS`` of another's prediction at any
step or segment midpoint; the ground truth does so for under 1 % of ETH/UCY's walkers, constant velocity for
8 %. This term is the same geometry made a hinge: for each pair of one window, at each dense point of the
predicted paths (:func:`dense_path`, the metric's subdivision), ``relu(distance - |p_i - p_j|)``. Pairs whose
*true* futures come that close too (people annotated shoulder to shoulder) are left out: the loss must not
push apart what the data puts together. With a ``margin`` above ``distance`` the hinge acts farther out,
``relu(min(margin, true gap) - |p_i - p_j|)``: a prediction that keeps only 0.2 m off another one collides
after a few centimetres of error, so the term asks for clearance, but never for more than the pair's true futures
keep (a group walking 0.3 m apart is pushed to 0.3 m, not to the margin).
"""

from __future__ import annotations

import torch
from torch import Tensor

from predictor.evaluation.metrics import COLLISION_INTER_PARTS
from predictor.model.network import PairIndex

_NORM_EPS = 1e-12  # inside the square root: a finite gradient for two exactly co-located points


def dense_path(paths: Tensor, inter_parts: int = COLLISION_INTER_PARTS) -> Tensor:
    """(N, T, 2) -> (N, (T - 1) * inter_parts + 1, 2), each segment linearly subdivided: the torch twin of
    :func:`predictor.evaluation.metrics.dense_path` (a test checks they agree), differentiable."""
    if paths.shape[1] == 1 or inter_parts == 1:
        return paths
    frac = torch.arange(inter_parts, dtype=paths.dtype, device=paths.device) / inter_parts
    start, end = paths[:, :-1, None], paths[:, 1:, None]
    inner = start + (end - start) * frac[None, None, :, None]
    return torch.cat((inner.reshape(paths.shape[0], -1, 2), paths[:, -1:]), dim=1)


def collision_hinge(predictions: Tensor, truth: Tensor, pairs: PairIndex, distance: float,
                    inter_parts: int = COLLISION_INTER_PARTS, margin: float | None = None) -> Tensor:
    """Mean over pedestrians of the summed hinge ``relu(target - |p_i - p_j|)`` (metres) over the dense points
    of each unordered pair (i, j) of a window whose true futures stay farther apart than ``distance``; ``target``
    is ``distance``, or with a ``margin`` the smaller of the margin and the pair's closest true gap.

    predictions, truth: (N, pred_len, 2) world positions of the predicted frames; 0 for a batch without pairs.
    """
    if margin is not None and margin < distance:
        raise ValueError(f"collision margin {margin} m must be at least the collision distance {distance} m")
    keep = pairs.i < pairs.j  # each unordered pair once (PairIndex lists both orders)
    i, j = pairs.i[keep], pairs.j[keep]
    n = predictions.shape[0]
    if i.numel() == 0:
        return predictions.sum() * 0.0
    with torch.no_grad():
        true_dense = dense_path(truth.to(predictions.dtype), inter_parts)
        true_gap = torch.linalg.vector_norm(true_dense[i] - true_dense[j], dim=-1).amin(dim=1)
        apart = true_gap > distance
        target = true_gap[apart].clamp(max=distance if margin is None else margin)[:, None]
    dense = dense_path(predictions, inter_parts)
    diff = dense[i[apart]] - dense[j[apart]]
    gap = torch.sqrt((diff ** 2).sum(-1) + _NORM_EPS)
    return torch.relu(target - gap).sum() / n
