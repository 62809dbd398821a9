"""The network's rollout, either recipe: observed frames teacher-forced, then the model fed its own predictions;
every predicted frame's inputs come from predicted positions only, and the future frames never leave it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import torch
from torch import Tensor

from predictor.model.batching import make_batch, size_sorted_batches
from predictor.model.denoise import denoise_observed
from predictor.model.improved import draw_trajectories, gaussian_from_covariance, local_rollout
from predictor.model.modes import hypotheses
from predictor.model.network import PairIndex, RolloutResult, SocialLSTM
from predictor.model.paper import world_rollout


@torch.no_grad()
def rollout(model: SocialLSTM, positions: Tensor, pairs: PairIndex, scorer: Any = None, obs_len: int = 8,
            pred_len: int = 12, dt: float = 0.4, sample: bool = False, generator: torch.Generator | None = None,
            inspect: bool = False) -> RolloutResult:
    """Observe ``positions[:, :obs_len]``, then predict ``pred_len`` frames (eval mode) feeding back the mean (or a
    sample); ``positions[:, obs_len:]`` is never read."""
    if positions.ndim != 3 or positions.shape[1] < obs_len or positions.shape[0] != pairs.n_peds:
        raise ValueError(f"positions must be ({pairs.n_peds}, >= {obs_len}, 2), got {tuple(positions.shape)}")
    if pred_len < 1 or obs_len < 1:
        raise ValueError(f"obs_len={obs_len}, pred_len={pred_len} must be >= 1")
    if model.config.uses_attention and scorer is None:
        raise ValueError(f"predictor.fusion={model.config.fusion!r} needs a scorer for the rollout")
    was_training = model.training
    model.eval()
    try:
        if not model.config.stepwise_frames:
            return world_rollout(model, positions, pairs, scorer, obs_len, pred_len, dt, sample=sample,
                                 generator=generator, inspect=inspect)
        res = local_rollout(model, positions, pairs, scorer, obs_len, pred_len, dt, sample=sample,
                            generator=generator, inspect=inspect)
    finally:
        model.train(was_training)
    gaussians = gaussian_from_covariance(res.mean_displacements, res.covariances, model.config.rho_max)
    return dataclasses.replace(res, gaussians=gaussians)


@torch.no_grad()
def sample_rollouts(model: SocialLSTM, positions: Tensor, pairs: PairIndex, scorer: Any, n_samples: int,
                    generator: torch.Generator, obs_len: int = 8, pred_len: int = 12,
                    dt: float = 0.4) -> Tensor:
    """(K, N, pred_len, 2): K draws around the `improved` rollout, or K tiled paper rollouts."""
    if model.config.stepwise_frames:
        r = rollout(model, positions[:, :obs_len], pairs, scorer, obs_len, pred_len, dt)
        return draw_trajectories(r.predictions, r.covariances, n_samples, generator)
    res = rollout(model, positions[:, :obs_len].repeat(n_samples, 1, 1), pairs.tiled(n_samples), scorer, obs_len,
                  pred_len, dt, sample=True, generator=generator)
    return res.predictions.view(n_samples, positions.shape[0], pred_len, 2)


@torch.no_grad()
def predict(model: SocialLSTM, windows: Any, scorer: Any, batch_windows: int = 256, max_pairs: int = 400_000,
            n_samples: int = 0, seed: int = 0, device: str = "cpu",
            denoise: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Deterministic rollouts (N, pred_len, 2) and with n_samples sampled ones (n_samples, N, pred_len, 2): a
    multimodal head's most likely hypotheses, else draws of the rollout's Gaussians. ``denoise``: the model's
    input filter (``denoise_last``) on; training's validation turns it off, the fit being judged on the tracks as
    annotated."""
    obs_len, pred_len, dt = int(windows.obs_len), int(windows.pred_len), float(windows.dt)
    if denoise and model.config.denoise_last:
        positions = np.array(windows.positions, copy=True)  # only the observed frames are read, and only they change
        positions[:, :obs_len] = denoise_observed(positions[:, :obs_len], windows.window_start,
                                                  model.config.denoise_last)
        windows = dataclasses.replace(windows, positions=positions)
    N = windows.positions.shape[0]
    det = np.zeros((N, pred_len, 2), dtype=np.float32)
    samples = np.zeros((n_samples, N, pred_len, 2), dtype=np.float32) if n_samples else None
    gen = torch.Generator(device=device).manual_seed(int(seed))
    tile = max(1, n_samples)
    if n_samples and model.config.modes and n_samples > model.config.modes:
        raise ValueError(f"eval.n_samples={n_samples}: this model's multimodal head has {model.config.modes} "
                         f"hypotheses (ask for at most that many)")
    for ids in size_sorted_batches(windows, batch_windows, max_pairs):
        b = make_batch(windows, ids)
        obs = b.positions[:, :obs_len].to(device)  # the future frames never leave this function
        pairs = b.pairs.to(device)
        res = rollout(model, obs, pairs, scorer, obs_len, pred_len, dt)
        det[b.rows] = res.predictions.cpu().numpy()
        if samples is not None and model.config.modes:  # the head's hypotheses, most likely first
            traj, _ = hypotheses(model, res.encoding, pred_len).ranked()
            samples[:, b.rows] = traj[:n_samples].cpu().numpy()
        elif samples is not None:
            # sub-batches bound the paper model's tiled rollouts; the `improved` model's draws are cut the same way
            start = 0
            for sub in np.array_split(np.arange(len(ids)), max(1, math.ceil(len(ids) * tile / batch_windows))):
                if sub.size == 0:
                    continue
                if res.covariances is not None:
                    n_rows = int(sum(windows.window_start[w + 1] - windows.window_start[w] for w in ids[sub]))
                    rows = slice(start, start + n_rows)
                    s = draw_trajectories(res.predictions[rows], res.covariances[rows], n_samples, gen)
                    samples[:, b.rows[rows]] = s.cpu().numpy()
                    start += n_rows
                else:
                    sb = make_batch(windows, ids[sub])
                    s = sample_rollouts(model, sb.positions[:, :obs_len].to(device), sb.pairs.to(device), scorer,
                                        n_samples, gen, obs_len, pred_len, dt)
                    samples[:, sb.rows] = s.cpu().numpy()
    return det, samples
