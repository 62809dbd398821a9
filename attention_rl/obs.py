"""CrowdEnv's Dict observation -> scorer features for the ego (the only target, index 0).

The ego is one more pedestrian to the feature function: index 0, humans 1..max_humans,
so the simulator and real data go through the very same :func:`frame_features`.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import torch
from torch import Tensor

from attention_rl.features import Features, FeatureSpec, frame_features

EGO_DIM = 9  # [px, py, vx, vy, radius, gx, gy, v_pref, theta]
HUMAN_DIM = 5  # [px, py, vx, vy, radius]


def _tensor(x: Tensor | np.ndarray, device: torch.device | None) -> Tensor:
    return x if isinstance(x, Tensor) else torch.as_tensor(np.asarray(x), device=device)


def observation_features(obs: Mapping[str, Tensor | np.ndarray], spec: FeatureSpec = FeatureSpec(),
                         drop_absent: bool = False) -> Features:
    """Features with Q = 1 (target = ego) of one observation or a batch (leading dims ``...``).

    ``ego`` (..., 9), ``humans`` (..., H, 5), ``mask`` (..., H) (1/True = present). The ego's
    heading (its theta) sets its frame when it stands still; humans standing still fall back to
    the world x axis (the observation carries no heading for them).

    ``drop_absent`` removes the human slots that are padding in every observation of the batch
    before computing anything (same values for what is kept, since absent pedestrians contribute
    nothing): a decision over 81 look-ahead states then costs what the humans present cost.
    """
    for key in ("ego", "humans", "mask"):
        if key not in obs:
            raise KeyError(f"observation lacks key {key!r} (has {sorted(obs)})")
    device = obs["ego"].device if isinstance(obs["ego"], Tensor) else None
    ego = _tensor(obs["ego"], device).to(torch.float32)
    humans = _tensor(obs["humans"], device).to(torch.float32)
    mask = _tensor(obs["mask"], device)
    if ego.shape[-1] != EGO_DIM or humans.shape[-1] != HUMAN_DIM:
        raise ValueError(f"ego (..., {EGO_DIM}) and humans (..., H, {HUMAN_DIM}) expected, got "
                         f"{tuple(ego.shape)} and {tuple(humans.shape)}")
    present_h = mask > 0.5 if mask.is_floating_point() else mask.to(torch.bool)
    if present_h.shape != humans.shape[:-1]:
        raise ValueError(f"mask shape {tuple(present_h.shape)} != humans shape[:-1] "
                         f"{tuple(humans.shape[:-1])}")

    if drop_absent:
        keep = present_h.reshape(-1, present_h.shape[-1]).any(dim=0).nonzero().squeeze(-1)
        humans, present_h = humans.index_select(-2, keep), present_h.index_select(-1, keep)
    people = torch.cat((ego[..., None, :HUMAN_DIM], humans), dim=-2)  # (..., P, 5), ego first
    P = people.shape[-2]
    present = torch.cat((torch.ones_like(present_h[..., :1]), present_h), dim=-1)
    headings = torch.cat((ego[..., None, 8], torch.zeros_like(humans[..., 0])), dim=-1)
    # only the target's (the ego's) goal is read: broadcast it instead of building padded rows
    goals = ego[..., None, 5:7].expand(*ego.shape[:-1], P, 2)
    v_pref = ego[..., None, 7].expand(*ego.shape[:-1], P)
    return frame_features(people[..., 0:2], people[..., 2:4], people[..., 4], present, headings=headings,
                          goals=goals, v_pref=v_pref, spec=spec,
                          targets=torch.zeros(1, dtype=torch.long, device=people.device))
