"""Joint separation of a rollout's predictions: predicted paths that pass through each other are pushed apart.

Why: the rollout predicts every pedestrian of a window together, so when two of its predictions come within a
body width of each other the model has, at that moment, predicted two people in one place: at least one of the
two is wrong, and a robot planning around them plans around a crowd that cannot exist. The collision hinge in
training (:mod:`predictor.model.collision`) makes that rarer; this step removes what is left, the way a
position-based crowd simulator resolves overlaps. It reads nothing but the predictions of the window: no
observed frame, no ground truth, no scorer (a test checks it is a function of the predictions alone).

The geometry is Col-I's (:func:`predictor.evaluation.metrics.collisions`): each segment between consecutive
predicted steps subdivided into ``inter_parts`` parts, the two people at the same fraction of the same segment.
Each iteration finds every pair's dense points closer than ``distance`` and moves both people half the overlap
apart along the line between them, each dense point's correction carried to the two predicted steps it lies
between (the least change of those two steps that moves the point so). Corrections of one iteration are summed
(Jacobi) and damped by the number of constraints acting on a step, so a person squeezed from several sides moves
once, not once per neighbour. ``iterations`` bounds the work; pairs left overlapping are not forced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from predictor.evaluation.metrics import COLLISION_INTER_PARTS
from predictor.model.collision import dense_path
from predictor.model.network import PairIndex

_NORM_EPS = 1e-9  # metres: a pair exactly co-located is pushed apart along x, not divided by zero


def interpolation_weights(pred_len: int, inter_parts: int, dtype: torch.dtype, device: torch.device) -> Tensor:
    """(D, T) matrix A with dense = A @ steps (the rows of :func:`dense_path`): each dense point's two steps."""
    # dense_path applied to the identity: path k is the indicator of step k, so its dense points are A[:, k]
    identity = torch.eye(pred_len, dtype=dtype, device=device)[:, :, None].expand(-1, -1, 2)
    return dense_path(identity.contiguous(), inter_parts)[..., 0].T  # (D, T)


def separate(predictions: Tensor, pairs: PairIndex, distance: float, iterations: int,
             inter_parts: int = COLLISION_INTER_PARTS) -> Tensor:
    """Predictions (N, T, 2) with the pairs of one window that come within ``distance`` pushed apart.

    Returns a new tensor; ``distance <= 0`` or ``iterations == 0`` returns the input unchanged. Pedestrians without
    a neighbour are never moved.
    """
    if distance <= 0 or iterations == 0 or predictions.shape[0] < 2:
        return predictions
    keep = pairs.i < pairs.j
    i, j = pairs.i[keep], pairs.j[keep]
    if i.numel() == 0:
        return predictions
    n, steps = predictions.shape[0], predictions.shape[1]
    weights = interpolation_weights(steps, inter_parts, predictions.dtype, predictions.device)  # (D, T)
    norm = (weights ** 2).sum(dim=1)  # (D,): the least-change rule moves step t by A[d, t] c / |A[d]|^2
    out = predictions.clone()
    for _ in range(iterations):
        dense = torch.einsum("dt,ntc->ndc", weights, out)
        diff = dense[i] - dense[j]  # (P, D, 2), from j to i
        gap = torch.linalg.vector_norm(diff, dim=-1)
        overlap = torch.relu(distance - gap)  # (P, D)
        active = overlap > 0
        if not bool(active.any()):
            break
        sub_p = active.any(dim=1)
        pi, pj, diff, gap, overlap, active = i[sub_p], j[sub_p], diff[sub_p], gap[sub_p], overlap[sub_p], active[sub_p]
        along_x = torch.zeros_like(diff)
        along_x[..., 0] = 1.0
        unit = torch.where((gap > _NORM_EPS)[..., None], diff / gap.clamp_min(_NORM_EPS)[..., None], along_x)
        push = (0.5 * overlap / norm)[..., None] * unit  # (P', D, 2): each of the two moves half the overlap
        step_push = torch.einsum("dt,pdc->ptc", weights, push)  # (P', T, 2) onto the steps
        touches = torch.einsum("dt,pd->pt", (weights > 0).to(out.dtype), active.to(out.dtype))  # (P', T)
        total = torch.zeros_like(out).index_add_(0, pi, step_push).index_add_(0, pj, -step_push)
        count = torch.zeros(n, steps, dtype=out.dtype, device=out.device)
        count.index_add_(0, pi, touches).index_add_(0, pj, touches)
        out = out + total / count.clamp_min(1.0)[..., None]
    return out


@dataclass(frozen=True)
class SeparationSettings:
    """``eval.separation`` / ``separation`` (conf/): how far apart predicted people are pushed (0 = off)."""

    distance: float = 0.0  # metres between two predicted centres (Col-I's threshold is 0.2)
    iterations: int = 20

    def __post_init__(self) -> None:
        if isinstance(self.distance, bool) or not isinstance(self.distance, (int, float)) \
                or not 0.0 <= self.distance <= 2.0:
            raise ValueError(f"distance must be a number of metres in [0, 2] (predicted people pushed apart), got {self.distance!r}")
        if isinstance(self.iterations, bool) or not isinstance(self.iterations, int) or self.iterations < 1:
            raise ValueError(f"iterations must be an integer >= 1 (of the separation step), got {self.iterations!r}")

    @property
    def on(self) -> bool:
        return self.distance > 0


def separate_paths(paths: np.ndarray, window_start: np.ndarray, settings: SeparationSettings) -> np.ndarray:
    """:func:`separate` for predicted paths (N, T, 2) laid out by windows (``window_start``, as a WindowSet's)."""
    if not settings.on or paths.shape[0] < 2:
        return paths
    pairs = PairIndex.from_sizes(np.diff(np.asarray(window_start, dtype=np.int64)))
    moved = separate(torch.as_tensor(np.asarray(paths, dtype=np.float64)), pairs, float(settings.distance),
                     int(settings.iterations))
    return moved.numpy().astype(paths.dtype)
