"""Social-NCE (Liu, Yan and Alahi, ICCV 2021): a contrastive loss that teaches the encoder where a walker will
*not* be: close to where its neighbours are going.

Why: the rollout loss only says where the walker went; whether a prediction that walks into a neighbour is
wrong is learned only from the few pairs that did come close. The contrastive term asks the encoder's state
at the last observed frame (its query) to tell the walker's true position ``k`` steps ahead (the positive key)
apart from positions just around each neighbour's true position at that step (the negatives: a ring of
``ring`` points at ``radius`` metres, the places a collision would put it). It reads the neighbours' *true*
futures, so it is a training loss only; the heads it trains are never used by a prediction.

Keys are expressed like everything else the network sees: relative to the walker's last observed position and
in its own frame (the frame of :mod:`predictor.model.improved`), with the horizon ``k / pred_len`` as a third
input. Query and keys are L2-normalised embeddings; logits are their dot products over ``temperature``.
Negatives of a neighbour farther than ``reach`` metres from the walker's true position at that step are
dropped: they are trivially told apart and only cost memory (UNIV's windows hold 50 people).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch
from torch import Tensor, nn

if TYPE_CHECKING:  # the network builds the heads: no import of it at run time
    from predictor.model.network import PairIndex


class ContrastHeads(nn.Module):
    """The query head (encoder state -> embedding) and the key encoder ((x, y, horizon) -> embedding)."""

    def __init__(self, hidden_dim: int, dim: int, width: int = 64) -> None:
        super().__init__()
        self.query = nn.Sequential(nn.Linear(hidden_dim, width), nn.ReLU(), nn.Linear(width, dim))
        self.key = nn.Sequential(nn.Linear(3, width), nn.ReLU(), nn.Linear(width, dim))

    def queries(self, hidden: Tensor) -> Tensor:
        return nn.functional.normalize(self.query(hidden), dim=-1)

    def keys(self, local_offsets: Tensor, horizon: Tensor) -> Tensor:
        return nn.functional.normalize(self.key(torch.cat((local_offsets, horizon[..., None]), dim=-1)), dim=-1)


def ring_offsets(ring: int, radius: float, dtype: torch.dtype, device: torch.device) -> Tensor:
    """(ring, 2): points on a circle of ``radius`` around a neighbour (the first along +x)."""
    angles = torch.arange(ring, dtype=dtype, device=device) * (2.0 * math.pi / ring)
    return radius * torch.stack((torch.cos(angles), torch.sin(angles)), dim=-1)


def _group_logsumexp(values: Tensor, groups: Tensor, n_groups: int) -> Tensor:
    """logsumexp of ``values`` per group id (every group non-empty)."""
    top = torch.full((n_groups,), -torch.inf, dtype=values.dtype, device=values.device)
    top = top.scatter_reduce(0, groups, values.detach(), reduce="amax", include_self=True)
    sums = torch.zeros(n_groups, dtype=values.dtype, device=values.device).index_add_(
        0, groups, torch.exp(values - top[groups]))
    return top + torch.log(sums)


def social_nce_loss(heads: ContrastHeads, hidden: Tensor, to_world: Tensor, last: Tensor, truth: Tensor,
                    pairs: PairIndex, temperature: float = 0.1, radius: float = 0.2, ring: int = 8,
                    reach: float = 2.0) -> Tensor:
    """Mean InfoNCE over (walker, horizon) with at least one negative; 0 (with a graph) when there is none.

    hidden (N, H): the encoder state at the last observed frame; to_world (N, 2, 2): each walker's frame ->
    world rotation; last (N, 2): its last observed world position; truth (N, T, 2): the true future (world).
    """
    n, steps = truth.shape[0], truth.shape[1]
    zero = hidden.sum() * 0.0 + sum(p.sum() * 0.0 for p in heads.parameters())
    if pairs.n_pairs == 0:
        return zero
    dtype, dev = hidden.dtype, hidden.device
    truth = truth.to(dtype)
    q = heads.queries(hidden)  # (N, D)
    horizon = (torch.arange(1, steps + 1, dtype=dtype, device=dev) / steps)  # (T,)
    to_local = to_world.transpose(1, 2)  # rotations: the inverse is the transpose

    def local(offsets_world: Tensor, rows: Tensor) -> Tensor:  # (..., 2) world offsets of walker rows
        return torch.einsum("mij,mj->mi", to_local[rows], offsets_world)

    # positives: (N, T)
    pos_world = (truth - last[:, None]).reshape(n * steps, 2)
    rows = torch.arange(n, device=dev).repeat_interleave(steps)
    pos_keys = heads.keys(local(pos_world, rows), horizon.repeat(n))
    pos_logit = (q[rows] * pos_keys).sum(-1) / temperature  # (N*T,)

    # negatives: pairs (i, j) x steps k where j's true position is within reach of i's, x ring points
    i, j = pairs.i, pairs.j
    gap = torch.linalg.vector_norm(truth[j] - truth[i], dim=-1)  # (E, T)
    e_idx, k_idx = torch.nonzero(gap <= reach, as_tuple=True)
    if e_idx.numel() == 0:
        return zero
    targets, others = i[e_idx], j[e_idx]
    ring_xy = ring_offsets(ring, radius, dtype, dev)  # (R, 2)
    neg_world = (truth[others, k_idx] - last[targets])[:, None] + ring_xy[None]  # (M, R, 2)
    neg_rows = targets.repeat_interleave(ring)
    neg_keys = heads.keys(local(neg_world.reshape(-1, 2), neg_rows), horizon[k_idx].repeat_interleave(ring))
    neg_logit = (q[neg_rows] * neg_keys).sum(-1) / temperature  # (M * R,)
    groups = (targets * steps + k_idx).repeat_interleave(ring)  # (walker, step) of each negative

    has_negative = torch.zeros(n * steps, dtype=torch.bool, device=dev)
    has_negative[groups] = True
    all_logits = torch.cat((pos_logit, neg_logit))
    all_groups = torch.cat((torch.arange(n * steps, device=dev), groups))
    denominator = _group_logsumexp(all_logits, all_groups, n * steps)
    return (denominator - pos_logit)[has_negative].mean()
