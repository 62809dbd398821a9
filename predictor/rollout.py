"""The test-time rollout: the model fed its own predictions, the scorer called at every step.

Observed frames are teacher-forced; every predicted frame's displacement, social grid, velocities,
headings and scorer weights come from predicted positions only (the scene layout and the scorer's
inputs are :mod:`predictor.scene`'s). With perfect predictions the rollout would see exactly the
training-time weights of :mod:`predictor.attention_cache`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from attention_rl.features import Features, next_headings
from predictor.model import Gaussian2D, PairIndex, SocialLSTM
from predictor.scene import (from_padded, present_mask, row_frame, scene_frames, scorer_features,
                            scorer_weights)


# ----------------------------------------------------------------------------------------------
# rollout


@dataclass
class RolloutResult:
    """Predicted positions and everything derived from observed/predicted positions on the way."""

    predictions: Tensor  # (N, pred_len, 2) positions of frames obs_len..obs_len+pred_len-1
    inputs: Tensor  # (N, obs_len + pred_len - 1, 2) positions fed at each step (observed, then predicted)
    attention: Tensor | None  # (obs_len + pred_len - 1, E) weights used at each step
    velocities: Tensor | None  # (W, steps, P_max, 2) scorer-input velocities of each step's frame
    headings: Tensor | None  # (W, steps, P_max)
    features: list[Features] = field(default_factory=list)  # per step, if inspect=True
    gaussians: Gaussian2D | None = None  # (N, pred_len) world Gaussian of each step (the `improved` model)
    covariances: Tensor | None = None  # (N, pred_len, 2, 2) their covariances, as computed (the `improved` model)


@torch.no_grad()
def rollout(model: SocialLSTM, positions: Tensor, pairs: PairIndex, scorer: Any = None, obs_len: int = 8,
            pred_len: int = 12, dt: float = 0.4, sample: bool = False, generator: torch.Generator | None = None,
            inspect: bool = False) -> RolloutResult:
    """Observe ``positions[:, :obs_len]`` (teacher forcing), then predict ``pred_len`` frames feeding
    back the Gaussian's mean (or a sample when ``sample``); displacements, social grid, velocities,
    headings and scorer weights of predicted frames come from predicted positions only. Frames
    ``positions[:, obs_len:]`` are never read (they may be absent or garbage).
    """
    if positions.ndim != 3 or positions.shape[1] < obs_len or positions.shape[0] != pairs.n_peds:
        raise ValueError(f"positions must be ({pairs.n_peds}, >= {obs_len}, 2), got {tuple(positions.shape)}")
    if pred_len < 1 or obs_len < 1:
        raise ValueError(f"obs_len={obs_len}, pred_len={pred_len} must be >= 1")
    use_att = model.config.uses_attention
    if use_att and scorer is None:
        raise ValueError(f"predictor.fusion={model.config.fusion!r} needs a scorer for the rollout")
    was_training = model.training
    model.eval()
    if model.config.stepwise_frames:  # the `improved` model: its own frames, residual on CV
        from predictor.equivariant import local_rollout

        try:
            res = local_rollout(model, positions, pairs, scorer, obs_len, pred_len, dt, sample=sample,
                                generator=generator, inspect=inspect)
        finally:
            model.train(was_training)
        return RolloutResult(predictions=res.predictions, inputs=res.inputs, attention=res.attention,
                             velocities=res.velocities, headings=res.headings, features=res.features,
                             gaussians=res.gaussians(model.config.rho_max), covariances=res.covariances)
    try:
        obs = positions[:, :obs_len].detach().to(torch.float32).clone()
        N = obs.shape[0]
        att_steps: list[Tensor] = []
        vel_steps: list[Tensor] = []
        head_steps: list[Tensor] = []
        feats: list[Features] = []
        if use_att:
            fr = scene_frames(obs, pairs, dt, scorer.spec.speed_eps)
            att_obs = scorer_weights(scorer, fr, pairs)
            att_steps.extend(att_obs.unbind(0))
            vel_steps.append(fr.velocities)
            head_steps.append(fr.headings)
            if inspect:
                feats.append(scorer_features(scorer, fr))
            heading_state = from_padded(fr.headings[:, -1], pairs)  # rows
            present = present_mask(pairs)
        disp = torch.zeros_like(obs)
        disp[:, 1:] = obs[:, 1:] - obs[:, :-1]
        state = model.init_state(N, obs.device)
        for t in range(obs_len):
            out, state = model.step(disp[:, t], obs[:, t], state, pairs, att_steps[t] if use_att else None)
        inputs = list(obs.unbind(1))
        preds = []
        for k in range(pred_len):
            g = model.gaussian(out)
            d = g.sample(generator) if sample else g.mu
            new = inputs[-1] + d
            preds.append(new)
            if k == pred_len - 1:
                break
            prev = inputs[-1]
            inputs.append(new)
            att = None
            if use_att:
                # the scorer's view of the new frame: velocity (x^t - x^(t-1)) / dt, heading forward-filled
                vel = (new - prev) / dt
                heading_state = next_headings(vel, heading_state, scorer.spec.speed_eps)
                fr = row_frame(pairs, present, new, vel, heading_state)
                att = scorer_weights(scorer, fr, pairs)[0]
                att_steps.append(att)
                vel_steps.append(fr.velocities)
                head_steps.append(fr.headings)
                if inspect:
                    feats.append(scorer_features(scorer, fr))
            out, state = model.step(new - prev, new, state, pairs, att)
        return RolloutResult(
            predictions=torch.stack(preds, dim=1),
            inputs=torch.stack(inputs, dim=1),
            attention=torch.stack(att_steps) if use_att else None,
            velocities=torch.cat(vel_steps, dim=1) if use_att else None,
            headings=torch.cat(head_steps, dim=1) if use_att else None,
            features=feats,
        )
    finally:
        model.train(was_training)


def tile_windows(positions: Tensor, pairs: PairIndex, k: int) -> tuple[Tensor, PairIndex]:
    """k copies of every window (copy-major), as one batch: k samples in one rollout."""
    sizes = (pairs.offsets[1:] - pairs.offsets[:-1]).repeat(k)
    return positions.repeat(k, 1, 1), PairIndex.from_sizes(sizes)


@torch.no_grad()
def sample_rollouts(model: SocialLSTM, positions: Tensor, pairs: PairIndex, scorer: Any, n_samples: int,
                    generator: torch.Generator, obs_len: int = 8, pred_len: int = 12,
                    dt: float = 0.4) -> Tensor:
    """n_samples stochastic rollouts at once (windows tiled): (K, N, pred_len, 2)."""
    if model.config.stepwise_frames and model.config.sampling == "trajectory":
        from predictor.equivariant import trajectory_samples  # one rollout, K correlated draws around it

        return trajectory_samples(model, positions[:, :obs_len], pairs, scorer, n_samples, generator, obs_len,
                                  pred_len, dt)
    pos_k, pairs_k = tile_windows(positions[:, :obs_len], pairs, n_samples)
    res = rollout(model, pos_k, pairs_k, scorer, obs_len, pred_len, dt, sample=True, generator=generator)
    return res.predictions.view(n_samples, positions.shape[0], pred_len, 2)
