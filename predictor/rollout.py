"""Scorer weights on scenes, their cache, batches of windows, and the test-time rollout.

The scorer is called on padded scenes: the windows of a batch become the scorer's frame axis
(W windows x P_max slots, absent slots masked), so one call covers a whole batch. Velocities are
finite differences and headings forward-filled (``attention_rl.features``), both causal: the
weights of frame t depend on frames <= t only. Training uses weights computed once on
ground-truth frames 0..T-2 (:func:`window_attention`, cached on disk); the rollout computes the
same quantities step by step from its own predictions (:func:`rollout`), so with perfect
predictions it would see exactly the training-time weights.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from attention_rl.features import Features, finite_difference_velocities, frame_features, last_headings
from predictor.model import Gaussian2D, PairIndex, SocialLSTM

logger = logging.getLogger(__name__)

ATTENTION_CACHE_VERSION = 1
SCORER_PAIRS_PER_CALL = 2_000_000  # (frame, target, neighbour) rows per precompute chunk (memory bound)
PADDING_RATIO = 1.25  # padded scorer slots W * P_max^2 per real slot sum P_w^2 allowed in one scorer batch


# ----------------------------------------------------------------------------------------------
# padded scene layout


def to_padded(x: Tensor, pairs: PairIndex, fill: float = 0.0) -> Tensor:
    """Rows (N, ...) -> (W, P_max, ...) with absent slots = fill."""
    out = x.new_full((pairs.n_windows * pairs.max_size, *x.shape[1:]), fill)
    out[pairs.slot] = x
    return out.view(pairs.n_windows, pairs.max_size, *x.shape[1:])


def present_mask(pairs: PairIndex) -> Tensor:
    m = torch.zeros(pairs.n_windows * pairs.max_size, dtype=torch.bool, device=pairs.i.device)
    m[pairs.slot] = True
    return m.view(pairs.n_windows, pairs.max_size)


@dataclass
class SceneFrames:
    """What the scorer sees for some frames of a padded batch (for inspection and leakage tests)."""

    positions: Tensor  # (W, T, P_max, 2)
    velocities: Tensor  # (W, T, P_max, 2)
    headings: Tensor  # (W, T, P_max)
    present: Tensor  # (W, T, P_max)


def scene_frames(positions: Tensor, pairs: PairIndex, dt: float, speed_eps: float,
                 initial_headings: Tensor | None = None) -> SceneFrames:
    """Padded kinematics of frames (N, T, 2): velocities (x^t - x^(t-1)) / dt (0 at the first
    frame given), headings forward-filled from ``initial_headings`` (W, P_max) (default 0)."""
    pos = to_padded(positions, pairs).transpose(1, 2).contiguous()  # (W, T, P, 2)
    T = pos.shape[1]
    pres = present_mask(pairs)[:, None, :].expand(-1, T, -1).contiguous()
    vel = finite_difference_velocities(pos, pres, dt)
    head = last_headings(vel, pres, speed_eps, initial=initial_headings)
    return SceneFrames(pos, vel, head, pres)


def scorer_weights(scorer: Any, frames: SceneFrames, pairs: PairIndex, frame_ids: slice | None = None) -> Tensor:
    """Scorer weights of the pairs, (T', E), for frames ``frame_ids`` of ``frames`` (default all)."""
    sl = frame_ids if frame_ids is not None else slice(None)
    pos, vel, head, pres = (x[:, sl] for x in (frames.positions, frames.velocities, frames.headings,
                                               frames.present))
    W, T, P = pres.shape
    w = scorer.attention(pos.reshape(W * T, P, 2), vel.reshape(W * T, P, 2), pres.reshape(W * T, P),
                         headings=head.reshape(W * T, P))
    w = w.to(pos.device).view(W, T, P * P).transpose(0, 1).reshape(T, W * P * P)
    return w[:, pairs.pair_slot]


def scorer_features(scorer: Any, frames: SceneFrames) -> Features:
    """The scorer's input features for ``frames`` (same call as inside FrozenScorer.attention)."""
    W, T, P = frames.present.shape
    return frame_features(frames.positions.reshape(W * T, P, 2), frames.velocities.reshape(W * T, P, 2),
                          None, frames.present.reshape(W * T, P), headings=frames.headings.reshape(W * T, P),
                          spec=scorer.spec)


# ----------------------------------------------------------------------------------------------
# batches of whole windows


@dataclass
class Batch:
    """Whole windows flattened: positions (N, T, 2), their pairs, and where they came from."""

    positions: Tensor
    pairs: PairIndex
    window_ids: np.ndarray  # (W,) ids in the source WindowSet
    rows: np.ndarray  # (N,) trajectory indices in the source WindowSet
    attention: Tensor | None = None  # (T-1, E) ground-truth scorer weights (training), if any


def ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenation of [starts[k], starts[k] + lengths[k]) (vectorised)."""
    starts, lengths = np.asarray(starts, dtype=np.int64), np.asarray(lengths, dtype=np.int64)
    total = int(lengths.sum())
    offsets = np.cumsum(lengths) - lengths
    return np.repeat(starts - offsets, lengths) + np.arange(total, dtype=np.int64)


def make_batch(windows: Any, window_ids: np.ndarray, attention: "WindowAttention | None" = None) -> Batch:
    """The given windows of a WindowSet as one batch (with their cached training weights)."""
    window_ids = np.asarray(window_ids, dtype=np.int64).reshape(-1)
    start = np.asarray(windows.window_start)
    sizes = start[window_ids + 1] - start[window_ids]
    rows = ranges(start[window_ids], sizes)
    pos = torch.from_numpy(np.ascontiguousarray(windows.positions[rows], dtype=np.float32))
    pairs = PairIndex.from_sizes(sizes)
    att = attention.gather(window_ids) if attention is not None else None
    return Batch(pos, pairs, window_ids, rows, att)


def size_sorted_batches(windows: Any, batch_windows: int, max_pairs: int | None = None,
                        max_padding: float = PADDING_RATIO) -> list[np.ndarray]:
    """Window id groups of similar size, in a fixed order: at most ``batch_windows`` windows,
    ``max_pairs`` padded (target, neighbour) slots W * P_max^2, and ``max_padding`` times the real
    number of slots sum P_w^2 (the scorer's cost is the padded count)."""
    sizes = np.diff(np.asarray(windows.window_start))
    order = np.argsort(sizes, kind="stable")
    out, cur, real = [], [], 0
    for w in order:
        p = int(sizes[w]) ** 2  # ascending sizes: the newest window sets the padded size
        padded = (len(cur) + 1) * p
        if cur and (len(cur) >= batch_windows or (max_pairs is not None and padded > max_pairs)
                    or padded > max_padding * (real + p)):
            out.append(np.array(cur, dtype=np.int64))
            cur, real = [], 0
        cur.append(int(w))
        real += p
    if cur:
        out.append(np.array(cur, dtype=np.int64))
    return out


# ----------------------------------------------------------------------------------------------
# training-time weights on ground truth, cached


@dataclass
class WindowAttention:
    """Ground-truth scorer weights of every window of a set: values (E_total, F) for frames 0..F-1,
    pairs of window w at rows [pair_start[w], pair_start[w+1]) in PairIndex's canonical order."""

    values: Tensor  # (E_total, F) float32
    pair_start: np.ndarray  # (W+1,) int64
    key: str = ""

    def gather(self, window_ids: np.ndarray) -> Tensor:
        """(F, E_batch) weights of a batch of windows (in PairIndex.from_sizes order)."""
        window_ids = np.asarray(window_ids, dtype=np.int64)
        rows = ranges(self.pair_start[window_ids], self.pair_start[window_ids + 1] - self.pair_start[window_ids])
        return self.values[torch.from_numpy(rows)].t().contiguous()


def scorer_fingerprint(scorer: Any) -> str:
    """Hash of the scorer's feature spec and weights: what its outputs depend on."""
    h = hashlib.sha256()
    h.update(json.dumps(scorer.spec.to_dict(), sort_keys=True).encode())
    module = getattr(scorer, "scorer", None)
    if module is None:
        raise TypeError(f"cannot fingerprint scorer of type {type(scorer).__name__} (no .scorer module)")
    for name, t in sorted(module.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def windows_fingerprint(windows: Any) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(windows.positions, dtype=np.float32).tobytes())
    h.update(np.ascontiguousarray(windows.window_start, dtype=np.int64).tobytes())
    return h.hexdigest()


def window_attention(scorer: Any, windows: Any, dt: float | None = None, n_frames: int | None = None,
                     cache_dir: str | os.PathLike | None = None) -> WindowAttention:
    """Scorer weights on ground truth for frames 0..n_frames-1 (default T-1: every frame that is an
    input under teacher forcing) of every window; read from / written to ``cache_dir`` if given,
    keyed by the scorer's weights, the windows' contents, dt and n_frames."""
    dt = float(dt if dt is not None else windows.dt)
    T = windows.positions.shape[1]
    F = int(n_frames if n_frames is not None else T - 1)
    start = np.asarray(windows.window_start, dtype=np.int64)
    sizes = np.diff(start)
    pair_start = np.concatenate([[0], np.cumsum(sizes * (sizes - 1))]).astype(np.int64)
    key = hashlib.sha256(json.dumps([ATTENTION_CACHE_VERSION, scorer_fingerprint(scorer),
                                     windows_fingerprint(windows), dt, F]).encode()).hexdigest()[:32]
    path = Path(cache_dir) / f"attention_{key}.pt" if cache_dir else None
    if path is not None and path.exists():
        try:
            blob = torch.load(path, weights_only=True)
            if blob["key"] == key and tuple(blob["values"].shape) == (int(pair_start[-1]), F):
                return WindowAttention(blob["values"], pair_start, key)
            logger.warning("attention cache %s does not match; recomputing", path)
        except Exception as exc:  # noqa: BLE001 - an unreadable entry is recomputed, never trusted
            logger.warning("attention cache %s unreadable (%s); recomputing", path, exc)
    values = torch.zeros(int(pair_start[-1]), F)
    per_window = max(1, SCORER_PAIRS_PER_CALL // F)
    for ids in size_sorted_batches(windows, batch_windows=len(sizes) or 1, max_pairs=per_window):
        batch = make_batch(windows, ids)
        frames = scene_frames(batch.positions[:, :F], batch.pairs, dt, scorer.spec.speed_eps)
        w = scorer_weights(scorer, frames, batch.pairs)  # (F, E_batch)
        dest = ranges(pair_start[ids], pair_start[ids + 1] - pair_start[ids])
        values[torch.from_numpy(dest)] = w.t().float()
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        os.close(fd)
        try:
            torch.save({"key": key, "values": values}, tmp)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    return WindowAttention(values, pair_start, key)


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
                             gaussians=res.gaussians(model.config.rho_max))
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
            heading_state = fr.headings[:, -1]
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
                fr = scene_frames(torch.stack((prev, new), dim=1), pairs, dt, scorer.spec.speed_eps,
                                  initial_headings=heading_state)
                last = slice(1, 2)
                att = scorer_weights(scorer, fr, pairs, last)[0]
                att_steps.append(att)
                vel_steps.append(fr.velocities[:, last])
                head_steps.append(fr.headings[:, last])
                if inspect:
                    feats.append(scorer_features(scorer, SceneFrames(*(x[:, last] for x in (
                        fr.positions, fr.velocities, fr.headings, fr.present)))))
                heading_state = fr.headings[:, -1]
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
