"""Synthetic ETH/UCY-like windows for the stage 2 tests (small, fast, no data files needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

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


def train_tiny_crowd_models(run_root, runs: int = 2, **train_options) -> list[list[dict]]:
    """``runs`` trainings, identical in every setting, of a fine-tuned crowd model (the scorer runs on every batch)
    for 2 epochs on 8 small synthetic windows, with the rollout recipe and ``train_options`` on top; their
    histories, for tests of what a training-time option does to the loop (counts, seeding)."""
    from attention_rl.scorer import random_scorer
    from predictor.model.network import ModelConfig
    from predictor.training.config import TrainConfig
    from predictor.training.loop import train

    train_set = synthetic_windows([3, 4, 2, 5, 3, 4, 2, 3], seed=0)
    val_set = synthetic_windows([3, 2], seed=1)
    model_cfg = ModelConfig(fusion="crowd", finetune_scorer=True, social_motion=True, frame="local", cv_residual=True,
                            reflect_average=True, dropout=0.0)
    cfg = TrainConfig(epochs=2, batch_windows=4, seed=5, num_threads=1, attention_cache_dir=None, eval_batch_windows=8,
                      optimizer="adamw", loss="rollout", collision_weight=1.0, **train_options)
    return [train(model_cfg, cfg, train_set, val_set, random_scorer(1), run_root / f"run{k}") for k in range(runs)]


def assert_resumes_identically(model_cfg: Any, train_cfg: Any, train_set: WindowSet, val_set: WindowSet,
                               run_dir: Path) -> None:
    """Trains uninterrupted (``run_dir/full``) and again killed after epoch 1 and resumed (``run_dir/part``):
    the two histories must agree epoch by epoch. Both runs' files stay for the caller's further checks."""
    from predictor.training.loop import train

    full = train(model_cfg, train_cfg, train_set, val_set, None, run_dir / "full")

    def crash(record: dict) -> None:
        if record.get("epoch") == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(model_cfg, train_cfg, train_set, val_set, None, run_dir / "part", logger=crash)
    resumed = train(model_cfg, train_cfg, train_set, val_set, None, run_dir / "part", resume=True)
    assert [h["epoch"] for h in resumed] == list(range(1, train_cfg.epochs + 1))
    for a, b in zip(full, resumed):
        for k in ("train_loss", "val_ade", "val_fde"):
            assert a[k] == pytest.approx(b[k], rel=1e-6, abs=1e-7), (a["epoch"], k)
