"""Synthetic ETH/UCY-like windows for the stage 2 tests (small, fast, no data files needed)."""

from __future__ import annotations

import numpy as np

from predictor.data.eth_ucy import WindowSet


def synthetic_windows(sizes: list[int], seed: int = 0, seq_len: int = 20, dt: float = 0.4,
                      area: float = 5.0, noise: float = 0.02, speed: float | None = None,
                      stem: str | None = None, report: dict | None = None) -> WindowSet:
    """Windows of pedestrians walking straight at ~1.2 m/s with jitter, crowded enough that
    neighbours fall into each other's social grid. ``speed`` fixes everyone's speed (none is drawn);
    ``stem`` names every window's file (default ``synth0``/``synth1`` alternating)."""
    rng = np.random.default_rng(seed)
    sizes_a = np.asarray(sizes, dtype=np.int64)
    n = int(sizes_a.sum())
    start = rng.uniform(0.0, area, size=(n, 1, 2))
    angle = rng.uniform(-np.pi, np.pi, size=(n, 1))
    speed = rng.uniform(0.8, 1.6, size=(n, 1)) if speed is None else np.full((n, 1), float(speed))
    vel = np.stack((np.cos(angle), np.sin(angle)), axis=-1) * speed[..., None]
    t = np.arange(seq_len, dtype=np.float64)[None, :, None] * dt
    pos = start + vel * t + rng.normal(0.0, noise, size=(n, seq_len, 2))
    W = sizes_a.size
    return WindowSet(
        positions=pos.astype(np.float32),
        window_index=np.repeat(np.arange(W), sizes_a),
        window_start=np.concatenate([[0], np.cumsum(sizes_a)]).astype(np.int64),
        file_stem=np.array([f"synth{w % 2}" if stem is None else stem for w in range(W)]),
        frame_ids=np.arange(W, dtype=np.int64) * 10,
        ped_ids=np.arange(n, dtype=np.int64),
        report={"synthetic": True} if report is None else report, obs_len=8, pred_len=seq_len - 8, dt=dt,
    )
