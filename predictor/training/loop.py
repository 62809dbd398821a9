"""The stage 2 training loop, either recipe: optimiser and schedule, validation, atomic checkpoints, resume.

RMSprop's first steps move every weight by about 10 x lr (its mean square starts at 0): a linear warm-up keeps
the NLL from blowing up. A resumed run trains exactly as an uninterrupted one.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from attention_rl.artifacts import atomic_torch_save, atomic_write, rng_state, seed_everything, set_rng_state
from predictor.evaluation import metrics
from predictor.model.network import ModelConfig
from predictor.model.rollout import predict
from predictor.training.attention_cache import scorer_fingerprint
from predictor.training.checkpoint import (
    CHECKPOINT_VERSION,
    attach_scorer_copy,
    build_model,
    load_checkpoint,
    scorer_network_entry,
)
from predictor.training.config import TrainConfig
from predictor.training.recipes import make_recipe

log = logging.getLogger(__name__)

RMSPROP_ALPHA = 0.99  # torch's default smoothing constant, as Alahi et al.'s RMSprop
METRIC_FIELDS = ("epoch", "train_loss", "val_loss", "val_ade", "val_fde", "val_col", "seconds")


class TrainingDivergedError(FloatingPointError):
    """A non-finite loss or gradient; the last good checkpoint is left untouched."""


def _emit(logger: Any, record: dict[str, Any]) -> None:
    text = " ".join(f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items())
    if logger is None:
        log.info(text)
    elif hasattr(logger, "info"):
        logger.info(text)
    elif callable(logger):
        logger(record)


def _write_metrics(path: Path, history: list[dict[str, Any]]) -> None:
    """metrics.csv rewritten whole and atomically: a crash or a resume never duplicates rows."""

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=METRIC_FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(history)

    atomic_write(path, write, mode=0o644)


def lr_schedule(cfg: TrainConfig, batches_per_epoch: int) -> Callable[[int], float]:
    """Learning-rate factor per step: linear warm-up, then constant or cosine to ``min_lr_ratio``."""
    warm = int(cfg.warmup_steps)
    total = max(1, int(cfg.epochs) * max(1, batches_per_epoch))

    def factor(step: int) -> float:
        up = min(1.0, (step + 1) / warm) if warm else 1.0
        if cfg.schedule == "constant":
            return up
        progress = min(1.0, max(0.0, (step - warm) / max(1, total - warm)))
        return up * (cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress)))

    return factor


def train(model_cfg: ModelConfig, train_cfg: TrainConfig, train_set: Any, val_set: Any, scorer: Any,
          run_dir: str | os.PathLike, resume: bool = False,
          logger: logging.Logger | Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Train (from ``last.pt`` if ``resume``); returns the history, one dict per epoch."""
    if train_cfg.num_threads:
        torch.set_num_threads(int(train_cfg.num_threads))
    device = train_cfg.device
    run_dir = Path(run_dir)
    ckpt_dir = Path(train_cfg.checkpoint_dir)
    ckpt_dir = ckpt_dir if ckpt_dir.is_absolute() else run_dir / ckpt_dir
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    last_path, best_path, csv_path = ckpt_dir / "last.pt", ckpt_dir / "best.pt", run_dir / "metrics.csv"

    recipe = make_recipe(model_cfg, train_cfg, train_set, val_set, scorer)
    seed_everything(train_cfg.seed)
    model = build_model(model_cfg, device)
    if model_cfg.finetune_scorer:  # before the optimizer: the scorer's weights are the model's now
        attach_scorer_copy(model, scorer)
    if train_cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(model.parameters(), lr=train_cfg.lr, weight_decay=train_cfg.weight_decay)
    else:
        opt = torch.optim.RMSprop(model.parameters(), lr=train_cfg.lr, alpha=RMSPROP_ALPHA)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_schedule(train_cfg, math.ceil(len(train_set)
                                                                                   / train_cfg.batch_windows)))
    history: list[dict[str, Any]] = []
    start_epoch, best_ade = 0, math.inf
    fingerprint = scorer_fingerprint(scorer) if (scorer is not None and model_cfg.uses_attention) else None

    if resume and last_path.exists():
        _, ckpt = load_checkpoint(last_path, device)
        if ckpt["model_config"] != model_cfg.to_dict():
            raise ValueError(f"resume: {last_path} was trained with model config {ckpt['model_config']}, "
                             f"not {model_cfg.to_dict()}")
        if ckpt.get("scorer_fingerprint") != fingerprint:
            raise ValueError(f"resume: {last_path} was trained with another scorer")
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        set_rng_state(ckpt["rng"])
        history = list(ckpt["history"])
        start_epoch, best_ade = int(ckpt["epoch"]), float(ckpt["best_val_ade"])
        _write_metrics(csv_path, history)
        _emit(logger, {"resumed_from_epoch": start_epoch})
    elif resume:
        _emit(logger, {"resume": f"no checkpoint at {last_path}, starting fresh"})
    if start_epoch == 0 and csv_path.exists():
        csv_path.unlink()

    def checkpoint(epoch: int) -> dict[str, Any]:
        return {"format_version": CHECKPOINT_VERSION, "model_config": model_cfg.to_dict(),
                "train_config": train_cfg.to_dict(), "model": model.state_dict(), "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(), "epoch": epoch, "history": history, "rng": rng_state(),
                "best_val_ade": best_ade, "scorer_fingerprint": fingerprint,
                "scorer_source": getattr(scorer, "source", None) if fingerprint is not None else None,
                **scorer_network_entry(model)}

    def diverged(what: str) -> TrainingDivergedError:
        kept = last_path if last_path.exists() else "(none yet)"
        return TrainingDivergedError(f"{what}; last good checkpoint kept at {kept}")

    for epoch in range(start_epoch, train_cfg.epochs):
        t0 = time.perf_counter()
        model.train()
        order = np.random.default_rng([train_cfg.seed, epoch]).permutation(len(train_set))
        batches = recipe.batches(order, epoch)
        total, count = 0.0, 0
        for k, ids in enumerate(tqdm(batches, desc=f"epoch {epoch + 1}/{train_cfg.epochs}", unit="batch",
                                     leave=False, disable=not train_cfg.progress_bar, mininterval=2.0,
                                     dynamic_ncols=True)):
            loss, n = recipe.loss(model, ids)
            if not torch.isfinite(loss):
                raise diverged(f"non-finite training loss {float(loss.detach())} at epoch {epoch + 1}, batch {k}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(model.parameters(), train_cfg.grad_clip)
            if not torch.isfinite(norm):
                raise diverged(f"non-finite gradient norm {float(norm)} at epoch {epoch + 1}, batch {k}")
            opt.step()
            sched.step()
            total += float(loss.detach()) * n
            count += n
        train_loss = total / max(count, 1)
        det, _ = predict(model, val_set, scorer, train_cfg.eval_batch_windows, train_cfg.eval_max_pairs, 0,
                         device=device, denoise=False)
        truth = val_set.positions[:, val_set.obs_len:]
        val_ade, val_fde = metrics.ade(det, truth), metrics.fde(det, truth)
        val_col = metrics.collision_rate(det, val_set.window_start)  # Col-I of the validation rollout
        record = {"epoch": epoch + 1, "train_loss": train_loss, "val_loss": recipe.val_loss(model, val_ade),
                  "val_ade": val_ade, "val_fde": val_fde, "val_col": val_col, "seconds": time.perf_counter() - t0}
        if not all(math.isfinite(record[k]) for k in ("train_loss", "val_loss")):
            raise diverged(f"non-finite loss at epoch {epoch + 1}: {record}")
        history.append(record)
        improved = record["val_ade"] < best_ade
        if improved:
            best_ade = record["val_ade"]
        ckpt = checkpoint(epoch + 1)
        if improved:  # best.pt first: a kill between the two writes never leaves a last.pt whose
            atomic_torch_save(ckpt, best_path)  # best_val_ade names a best.pt that was not written
        atomic_torch_save(ckpt, last_path)
        _write_metrics(csv_path, history)
        _emit(logger, record)
    return history
