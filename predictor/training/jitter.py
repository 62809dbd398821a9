"""Observation jitter: annotation noise on the observed frames of training windows (``train.jitter_augment``).

Why: the recordings were annotated two ways. The UCY scenes (UNIV, ZARA) are splines sampled every 0.4 s, so a
walker's last observed step is an excellent velocity estimate; the BIWI scenes (ETH, HOTEL) were clicked frame by
frame, and their positions jitter by about 1.5 cm (the lag-one correlation of successive changes of step is -0.24
to -0.41 there, near white noise's -0.5, against +0.22 to +0.26 on UCY; the median second difference of the
observed positions is 0.04-0.08 m on BIWI against under 0.02 m on UCY). A leave-one-scene-out fold that tests on
ETH or HOTEL trains almost only on UCY walkers (over 97 % of either fold's training trajectories), so the model
learns that the last step is the velocity, and on HOTEL's slow walkers a least-squares line through the eight
observed points beats both constant velocity and the model (``results/social/README.md``, "Annotation noise").
Jittering some training windows is meant to teach the model to smooth a noisy track and to trust a clean one.

How: with probability ``probability`` a window's observed frames (every walker of it, every observed frame) get
independent Gaussian noise per axis whose standard deviation is drawn uniformly from [``min_std``, ``max_std``]
metres for that window (``min_std`` = ``max_std``: one level); the future frames, which are the targets, are never
touched. Training only: nothing here runs at validation or test time. Measured on ETH/UCY (seed 1, five folds) it
helps ETH and HOTEL and costs UNIV and ZARA as much, so the recipe keeps it off.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from predictor.model.network import PairIndex


def jitter_windows(positions: Tensor, pairs: PairIndex, rng: np.random.Generator, probability: float,
                   max_std: float, obs_len: int, min_std: float = 0.0) -> tuple[Tensor, int]:
    """``positions`` (N, T, 2), window-contiguous as ``pairs`` says, with noise on the observed frames of some
    windows (the module docstring says how and why); returns the new positions and how many windows were jittered.
    ``probability`` or ``max_std`` 0 returns the batch as it is."""
    W = pairs.n_windows
    if probability <= 0 or max_std <= 0 or W == 0:
        return positions, 0
    chosen = rng.random(W) < probability
    std = np.where(chosen, rng.uniform(min_std, max_std, W), 0.0)
    noise = rng.standard_normal((positions.shape[0], obs_len, 2))
    per_row = std[pairs.window.cpu().numpy()]  # (N,) the window's standard deviation for each of its walkers
    noise = torch.as_tensor(noise * per_row[:, None, None], dtype=positions.dtype, device=positions.device)
    jittered = positions.clone()
    jittered[:, :obs_len] = jittered[:, :obs_len] + noise
    return jittered, int(chosen.sum())
