"""Model-free baselines reported beside every model, on the same windows (vectorised over trajectories)."""
from __future__ import annotations

import numpy as np


def _check_obs(obs: np.ndarray, pred_len: int) -> np.ndarray:
    obs = np.asarray(obs)
    if obs.ndim != 3 or obs.shape[-1] != 2 or obs.shape[1] < 2:
        raise ValueError(f"observed trajectories must be (N, obs_len >= 2, 2), got shape {obs.shape}")
    if isinstance(pred_len, bool) or not isinstance(pred_len, (int, np.integer)) or pred_len < 1:
        raise ValueError(f"pred_len={pred_len!r} must be a positive integer")
    return obs


def constant_velocity(obs: np.ndarray, pred_len: int = 12) -> np.ndarray:
    """(N, pred_len, 2): the last observed displacement repeated, x_{t+k} = x_t + k (x_t - x_{t-1})."""
    obs = _check_obs(obs, pred_len)
    last = obs[:, -1:].astype(np.float64)
    step = last - obs[:, -2:-1]
    k = np.arange(1, pred_len + 1, dtype=np.float64)[None, :, None]
    return (last + k * step).astype(obs.dtype if np.issubdtype(obs.dtype, np.floating) else np.float64)


def linear_fit(obs: np.ndarray, pred_len: int = 12) -> np.ndarray:
    """(N, pred_len, 2): least-squares line x(t), y(t) = a + b t through the observed points
    (t = 0..obs_len-1), extrapolated to t = obs_len..obs_len+pred_len-1."""
    obs = _check_obs(obs, pred_len)
    obs_len = obs.shape[1]
    t = np.arange(obs_len, dtype=np.float64)
    t_centred = t - t.mean()
    values = obs.astype(np.float64)
    mean = values.mean(axis=1, keepdims=True)  # (N, 1, 2)
    slope = np.einsum("t,ntc->nc", t_centred, values - mean)[:, None, :] / np.sum(t_centred**2)
    future_t = np.arange(obs_len, obs_len + pred_len, dtype=np.float64) - t.mean()
    out = mean + slope * future_t[None, :, None]
    return out.astype(obs.dtype if np.issubdtype(obs.dtype, np.floating) else np.float64)
