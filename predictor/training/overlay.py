"""Crowd overlay: denser training scenes made of two real ones (``train.overlay_augment``).

Why: a leave-one-scene-out fold may test on crowds denser than any of its training scenes. The UNIV fold trains on
every recording but the two dense university ones (at its last observed frame a walker has 2.0 others in its 4 m
grid on average in training and validation, 4.5 in the test scenes, up to 23 against 10), and there the model's
neighbour pathway extrapolates: it brakes the walkers of a dense crowd, those who keep walking straight included
(``results/social/README.md``, "Denser crowds than training"). Overlaying two windows of a batch gives the model
dense scenes whose every path is a real one.

How: the windows of a batch are paired at random; with probability ``probability`` a pair becomes one window,
the second crowd rotated by a random angle about its centre (its walkers' mean position at the last observed frame)
and moved onto the first's centre plus a random offset within ``spread`` metres. The two crowds never saw each
other, so an overlay is kept only if no walker of one comes within ``clearance`` metres of a walker of the other
at any frame (observed or future) of the true paths: their not reacting to each other is then what real people
that far apart would mostly do. Up to ``tries`` placements are drawn; a pair none of which fits stays two
windows. Training only: nothing here runs at validation or test time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from predictor.model.network import PairIndex


@dataclass(frozen=True)
class OverlayCount:
    """What one batch's overlay did: windows in, pairs merged, pairs tried and refused (every placement too close)."""

    windows: int
    merged: int
    refused: int


def _placed(crowd: Tensor, centre: Tensor, target: Tensor, theta: float, offset: np.ndarray) -> Tensor:
    """``crowd`` (n, T, 2) rotated by ``theta`` about ``centre`` and moved so that the centre lands on
    ``target + offset``."""
    c, s = math.cos(theta), math.sin(theta)
    rot = torch.tensor([[c, -s], [s, c]], dtype=crowd.dtype, device=crowd.device)
    shift = target + torch.as_tensor(offset, dtype=crowd.dtype, device=crowd.device)
    return torch.einsum("ij,ntj->nti", rot, crowd - centre) + shift


def _closest_gap(a: Tensor, b: Tensor) -> float:
    """The smallest distance between a walker of ``a`` (n, T, 2) and one of ``b`` (m, T, 2) at the same frame."""
    return float(torch.linalg.vector_norm(a[:, None] - b[None], dim=-1).min())


def overlay_windows(positions: Tensor, pairs: PairIndex, rng: np.random.Generator, probability: float,
                    clearance: float, spread: float, obs_len: int, tries: int = 4
                    ) -> tuple[Tensor, PairIndex, OverlayCount]:
    """The batch's windows (``positions`` (N, T, 2), window-contiguous as ``pairs`` says) with some pairs of them
    overlaid into one (the module docstring says how and why); returns the new positions, their
    :class:`~predictor.model.network.PairIndex` and what was done. ``probability`` 0 returns the batch as it is."""
    W = pairs.n_windows
    if probability <= 0 or W < 2:
        return positions, pairs, OverlayCount(W, 0, 0)
    offsets = pairs.offsets.tolist()
    order = rng.permutation(W)
    groups: list[list[int]] = []
    merged = refused = 0
    pieces: list[Tensor] = [positions[offsets[w]:offsets[w + 1]] for w in range(W)]
    for k in range(0, W - 1, 2):
        a, b = int(order[k]), int(order[k + 1])
        if rng.random() >= probability:
            groups += [[a], [b]]
            continue
        crowd_a, crowd_b = pieces[a], pieces[b]
        target = crowd_a[:, obs_len - 1].mean(0)
        centre = crowd_b[:, obs_len - 1].mean(0)
        for _ in range(tries):
            theta = float(rng.uniform(0.0, 2.0 * math.pi))
            radius, angle = spread * math.sqrt(float(rng.random())), float(rng.uniform(0.0, 2.0 * math.pi))
            moved = _placed(crowd_b, centre, target, theta, np.array([radius * math.cos(angle),
                                                                      radius * math.sin(angle)]))
            if _closest_gap(crowd_a, moved) >= clearance:
                pieces[b] = moved
                groups.append([a, b])
                merged += 1
                break
        else:
            groups += [[a], [b]]
            refused += 1
    if W % 2:
        groups.append([int(order[-1])])
    if merged == 0:
        return positions, pairs, OverlayCount(W, 0, refused)
    rows = [pieces[w] for group in groups for w in group]
    sizes = [sum(offsets[w + 1] - offsets[w] for w in group) for group in groups]
    new_pairs = PairIndex.from_sizes(sizes).to(positions.device)
    return torch.cat(rows), new_pairs, OverlayCount(W, merged, refused)
