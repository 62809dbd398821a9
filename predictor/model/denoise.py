"""The predictor's input filter for hand-clicked tracks: a least-squares line through each walker's last observed
positions, in scenes whose observed tracks carry annotation noise.

BIWI's recordings (ETH, HOTEL) were clicked by hand at 2.5 fps and jitter by a few centimetres; UCY's are splines
and do not. A model that continues the last observed step carries the jitter into its forecast, where a fitted line
averages it out. The two kinds of track tell themselves apart by their observed second differences: position noise
makes consecutive ones anti-correlated (white noise: -2/3), smooth motion makes them positively correlated
(UCY's windows: +0.07 to +0.48, 10th to 90th percentile). Pooled over every walker of a scene, its sign tells
them apart with no threshold to tune: negative in 84-100 % of the windows of BIWI's files (ETH on either clock,
HOTEL) and in 0-4 % of UCY's. It reads the observed frames only. Not learned and not trained through: training
reads the tracks as annotated, and so does its validation."""
from __future__ import annotations

import numpy as np


def lag_one_correlation(observed: np.ndarray, scene_start: np.ndarray) -> np.ndarray:
    """(S,) correlation of consecutive observed second differences, pooled over each scene's walkers.

    ``observed`` (N, T, 2) positions, ``scene_start`` (S + 1,) row offsets of the scenes; 0 where a scene has no
    second differences to compare (T < 4 or no motion)."""
    observed = np.asarray(observed, dtype=np.float64)
    n_scenes = len(scene_start) - 1
    if observed.shape[1] < 4 or n_scenes == 0:
        return np.zeros(n_scenes)
    second = observed[:, 2:] - 2.0 * observed[:, 1:-1] + observed[:, :-2]  # (N, T - 2, 2)
    now, nxt = second[:, :-1].reshape(len(second), -1), second[:, 1:].reshape(len(second), -1)
    scene = np.repeat(np.arange(n_scenes), np.diff(scene_start))
    cross = np.bincount(scene, (now * nxt).sum(1), minlength=n_scenes)
    scale = np.sqrt(np.bincount(scene, (now * now).sum(1), minlength=n_scenes)
                    * np.bincount(scene, (nxt * nxt).sum(1), minlength=n_scenes))
    return np.where(scale > 0, cross / np.where(scale > 0, scale, 1.0), 0.0)


def line_through_last(observed: np.ndarray, last: int) -> np.ndarray:
    """``observed`` with each track's last ``last`` positions replaced by their least-squares line (in time)."""
    observed = np.asarray(observed, dtype=np.float64)
    n, steps, _ = observed.shape
    last = min(int(last), steps)
    t = np.arange(last, dtype=np.float64) - (last - 1) / 2.0  # centred: slope and mean decouple
    points = observed[:, steps - last:]
    mean = points.mean(axis=1, keepdims=True)
    slope = (t[None, :, None] * (points - mean)).sum(axis=1, keepdims=True) / (t * t).sum()
    out = observed.copy()
    out[:, steps - last:] = mean + slope * t[None, :, None]
    return out


def denoise_observed(observed: np.ndarray, scene_start: np.ndarray, last: int) -> np.ndarray:
    """The observed tracks the model reads: in each scene whose second differences anti-correlate, every
    track's last ``last`` positions on their fitted line; elsewhere (and with ``last`` < 2) as recorded."""
    observed = np.asarray(observed)
    if last < 2 or observed.shape[0] == 0:
        return observed
    noisy = lag_one_correlation(observed, scene_start) < 0.0
    rows = np.repeat(noisy, np.diff(scene_start))
    if not rows.any():
        return observed
    out = np.array(observed, copy=True)
    out[rows] = line_through_last(observed[rows], last).astype(observed.dtype)
    return out
