"""Training (teacher forcing, bivariate Gaussian NLL, RMSprop) and evaluation of the stage 2 model.

* Loss: mean NLL of the ground-truth displacement into every frame ``loss_from_frame..T-1``.
  The default 1 covers all 19 steps of a 20-frame window, as Alahi et al. train (the observed
  part is teacher-forced at test time too, so its steps are honest supervision); 8 would restrict
  the loss to the 12 predicted frames.
* Attention weights at training time come from the frozen scorer on ground-truth frames and
  are computed once per (scorer weights, windows) and cached (``predictor.attention_cache.window_attention``).
* Checkpoints (``last.pt`` every epoch, ``best.pt`` by validation ADE) are plain dicts of tensors
  and builtins, readable with ``torch.load(weights_only=True)``, written atomically. ``metrics.csv``
  is rewritten from the checkpoint's history on resume, so a crash never duplicates rows.
* RMSprop warm-up: torch's RMSprop starts its running mean square at 0, so its first steps move
  every weight by ~10 x lr (lr / sqrt(1 - alpha)); at lr 0.003 that blew the NLL up to ~1e4 on
  ETH/UCY before it recovered. A linear warm-up over ``warmup_steps`` updates avoids it.
* One seed drives torch (initialisation, dropout) and numpy; the epoch's window order is drawn
  from ``numpy.random.default_rng([seed, epoch])`` so a resumed run shuffles exactly as an
  uninterrupted one, and the torch RNG state is restored from the checkpoint.
"""

from __future__ import annotations

import csv
import dataclasses
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from tqdm.auto import tqdm

from attention_rl.artifacts import (
    atomic_torch_save,
    atomic_write,
    check_header,
    checked_torch_load,
    rng_state,
    seed_everything,
    set_rng_state,
)
from predictor import metrics
from predictor.equivariant import draw_trajectories, rollout_loss
from predictor.model import ModelConfig, SocialLSTM, sequence_nll
from predictor.attention_cache import WindowAttention, scorer_fingerprint, window_attention
from predictor.batching import make_batch, size_sorted_batches
from predictor.rollout import rollout, sample_rollouts

log = logging.getLogger(__name__)

CHECKPOINT_VERSION = 1
OPTIMIZERS = ("rmsprop", "adamw")
SCHEDULES = ("constant", "cosine")
LOSSES = ("teacher_forced_nll", "rollout")
AUGMENTS = ("none", "reflect", "rotate_reflect")
METRIC_FIELDS = ("epoch", "train_loss", "val_loss", "val_ade", "val_fde", "seconds")


class TrainingDivergedError(FloatingPointError):
    """A non-finite loss or gradient; the last good checkpoint is left untouched."""


class CheckpointError(ValueError):
    """A checkpoint file that cannot be used (truncated, corrupt, other format, carries code);
    the message names the file and what is wrong."""


_CHECKPOINT_KEYS = ("format_version", "model_config", "model")


@dataclass
class TrainConfig:
    """Alahi et al.'s optimiser settings as defaults; the schema of conf/stage2.yaml's ``train`` (the recipes
    set the rest; pipelines.schema). Dropout is a model
    setting (``ModelConfig.dropout``)."""

    lr: float = 0.003
    rmsprop_alpha: float = 0.99  # torch's default smoothing constant
    epochs: int = 30
    batch_windows: int = 16  # whole windows per batch (~170 pedestrians; 175 updates per ETH-fold epoch)
    warmup_steps: int = 100  # linear learning-rate warm-up (optimizer steps); 0 = none
    grad_clip: float = 10.0  # max global L2 norm of the gradient
    loss_from_frame: int = 1  # NLL over target frames loss_from_frame..T-1 (1 = all steps, 8 = predicted only)
    seed: int = 0
    device: str = "cpu"
    num_threads: int | None = 1  # torch intra-op threads (None = leave torch's setting); 2 thrash under load
    checkpoint_dir: str = "checkpoints"  # relative to run_dir unless absolute
    attention_cache_dir: str | None = ".cache/attention"  # scorer weights on ground truth (None = no cache)
    progress_bar: bool = False  # a tqdm bar over each epoch's batches (the pipeline turns it on)
    eval_batch_windows: int = 256  # windows per rollout batch at validation / test time
    eval_max_pairs: int = 400_000  # padded scorer slots per rollout batch (memory bound)
    # the `improved` recipe (conf/recipe/improved.yaml); the defaults are the paper's training
    optimizer: str = "rmsprop"  # rmsprop | adamw
    weight_decay: float = 0.0  # AdamW's decoupled weight decay
    schedule: str = "constant"  # constant (after warm-up) | cosine (decay to lr * min_lr_ratio at the last epoch)
    min_lr_ratio: float = 0.0
    loss: str = "teacher_forced_nll"  # teacher_forced_nll | rollout (free-running, ADE-aligned + small NLL)
    nll_weight: float = 0.01  # rollout loss: weight of the NLL term (keeps sigma/rho meaningful)
    fde_weight: float = 0.0  # rollout loss: weight of an extra FDE term
    augment: str = "none"  # none | reflect | rotate_reflect: random whole-scene transforms of training windows
    patience: int = 0  # stop after this many epochs without a better validation ADE (0 = never)
    mirror_in_training: bool = True  # False: train one copy (not the mirror average) on randomly reflected
    #                                  scenes, half the cost; validation and test still average (the model's setting)

    def __post_init__(self) -> None:
        if not self.lr > 0:
            raise ValueError(f"train.lr must be > 0, got {self.lr}")
        choices = {"optimizer": OPTIMIZERS, "schedule": SCHEDULES, "loss": LOSSES, "augment": AUGMENTS}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f"train.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        for name in ("weight_decay", "min_lr_ratio", "nll_weight", "fde_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
                raise ValueError(f"train.{name} must be a number >= 0, got {value!r}")
        if self.min_lr_ratio > 1:
            raise ValueError(f"train.min_lr_ratio must be <= 1, got {self.min_lr_ratio}")
        if not isinstance(self.mirror_in_training, bool):
            raise ValueError(f"train.mirror_in_training must be true or false, got {self.mirror_in_training!r}")
        if isinstance(self.patience, bool) or not isinstance(self.patience, (int, np.integer)) or self.patience < 0:
            raise ValueError(f"train.patience must be an integer >= 0, got {self.patience!r}")
        for name in ("epochs", "batch_windows", "eval_batch_windows", "eval_max_pairs", "loss_from_frame"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"train.{name} must be an integer, got {value!r}")
        if self.num_threads is not None and (isinstance(self.num_threads, bool)
                                             or not isinstance(self.num_threads, (int, np.integer))
                                             or self.num_threads < 0):
            raise ValueError(f"train.num_threads must be a non-negative integer or null, got {self.num_threads!r}")
        for name in ("epochs", "batch_windows", "eval_batch_windows", "eval_max_pairs"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
        if int(self.warmup_steps) < 0:
            raise ValueError(f"train.warmup_steps must be >= 0, got {self.warmup_steps}")
        if not self.grad_clip > 0:
            raise ValueError(f"train.grad_clip must be > 0, got {self.grad_clip}")
        if int(self.loss_from_frame) < 1:
            raise ValueError(f"train.loss_from_frame must be >= 1, got {self.loss_from_frame}")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"TrainConfig: unknown fields {sorted(unknown)}")
        return cls(**d)


# ----------------------------------------------------------------------------------------------
# helpers


def _emit(logger: Any, record: dict[str, Any]) -> None:
    text = " ".join(f"{k}={v:.4f}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items())
    if logger is None:
        log.info(text)
    elif hasattr(logger, "info"):
        logger.info(text)
    elif callable(logger):
        logger(record)


def _write_metrics(path: Path, history: list[dict[str, Any]]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=METRIC_FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(history)

    atomic_write(path, write, mode=0o644)


def _append_metrics(path: Path, record: dict[str, Any]) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=METRIC_FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow(record)


def lr_schedule(cfg: TrainConfig, batches_per_epoch: int) -> Callable[[int], float]:
    """Learning-rate factor per optimizer step: linear warm-up, then constant or a cosine decay to
    ``min_lr_ratio`` at the end of the last epoch (without a decay, validation ADE jumped between epochs)."""
    warm = int(cfg.warmup_steps)
    total = max(1, int(cfg.epochs) * max(1, batches_per_epoch))

    def factor(step: int) -> float:
        up = min(1.0, (step + 1) / warm) if warm else 1.0
        if cfg.schedule == "constant":
            return up
        progress = min(1.0, max(0.0, (step - warm) / max(1, total - warm)))
        return up * (cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress)))

    return factor


def augment_windows(positions: torch.Tensor, pairs: Any, rng: np.random.Generator, kind: str) -> torch.Tensor:
    """Each window of a batch rotated by a random angle (``rotate_reflect``) and mirrored with probability
    1/2: whole scenes, so every pedestrian and its neighbours move together."""
    W = pairs.n_windows
    theta = rng.uniform(0.0, 2.0 * math.pi, W) if kind == "rotate_reflect" else np.zeros(W)
    flip = np.where(rng.random(W) < 0.5, -1.0, 1.0)
    c, s = np.cos(theta), np.sin(theta)
    a = np.stack((np.stack((c, -s * flip), -1), np.stack((s, c * flip), -1)), -2)  # R @ diag(1, flip)
    a_rows = torch.as_tensor(a, dtype=positions.dtype, device=positions.device)[pairs.window.to(positions.device)]
    return torch.einsum("nij,ntj->nti", a_rows, positions)


def size_bucketed_batches(windows: Any, order: np.ndarray, batch_windows: int,
                          rng: np.random.Generator) -> list[np.ndarray]:
    """Batches of similar-sized windows in a shuffled order: sort the shuffled ``order`` by size (stable,
    so ties stay shuffled), cut it into batches of ``batch_windows``, shuffle the batches."""
    sizes = np.diff(np.asarray(windows.window_start))[order]
    by_size = order[np.argsort(sizes, kind="stable")]
    batches = [by_size[k:k + batch_windows] for k in range(0, len(by_size), batch_windows)]
    return [batches[i] for i in rng.permutation(len(batches))]


def _epochs_since_best(history: list[dict[str, Any]]) -> int:
    best = min(range(len(history)), key=lambda k: history[k]["val_ade"])
    return len(history) - 1 - best


def recipe_of(checkpoint: dict[str, Any], model: SocialLSTM) -> str:
    """The recipe a checkpoint was trained by: the one it records, else told from its model
    (checkpoints from before conf/recipe/ are all `paper`)."""
    recorded = checkpoint.get("recipe")
    if isinstance(recorded, str) and recorded:
        return recorded
    return "improved" if model.config.stepwise_frames else "paper"


def build_model(model_cfg: ModelConfig, device: str = "cpu") -> SocialLSTM:
    return SocialLSTM(model_cfg).to(device)


def load_checkpoint(path: str | os.PathLike, device: str = "cpu") -> tuple[SocialLSTM, dict[str, Any]]:
    """A model from a checkpoint file (weights_only) and the raw checkpoint dict; any problem raises
    :class:`CheckpointError` naming the file and what is wrong."""
    ckpt = check_header(checked_torch_load(path, CheckpointError, "stage 2 checkpoint", device), path,
                        CheckpointError, CHECKPOINT_VERSION, _CHECKPOINT_KEYS)
    try:
        model = build_model(ModelConfig.from_dict(dict(ckpt["model_config"])), device)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: bad model_config: {exc}") from exc
    try:
        model.load_state_dict(ckpt["model"])
    except (RuntimeError, TypeError, KeyError) as exc:
        raise CheckpointError(f"{path}: the model weights do not fit its model_config: {exc}") from exc
    return model, ckpt


def _attention_for(model_cfg: ModelConfig, scorer: Any, windows: Any, cache_dir: str | None) -> WindowAttention | None:
    if not model_cfg.uses_attention:
        return None
    if scorer is None:
        raise ValueError(f"predictor.fusion={model_cfg.fusion!r} needs a scorer")
    return window_attention(scorer, windows, cache_dir=cache_dir)


@torch.no_grad()
def teacher_forced_loss(model: SocialLSTM, windows: Any, attention: WindowAttention | None, batch_windows: int,
                        from_frame: int, device: str = "cpu") -> float:
    """Mean NLL over a whole set (eval mode), weighted by the number of (pedestrian, step) terms."""
    was = model.training
    model.eval()
    total, count = 0.0, 0
    for ids in size_sorted_batches(windows, batch_windows):
        b = make_batch(windows, ids, attention)
        pos = b.positions.to(device)
        raw = model(pos, b.pairs.to(device), None if b.attention is None else b.attention.to(device))
        n = pos.shape[0] * (pos.shape[1] - from_frame)
        total += float(sequence_nll(model, raw, pos, from_frame)) * n
        count += n
    model.train(was)
    return total / max(count, 1)


@torch.no_grad()
def predict(model: SocialLSTM, windows: Any, scorer: Any, batch_windows: int = 256, max_pairs: int = 400_000,
            n_samples: int = 0, seed: int = 0, device: str = "cpu") -> tuple[np.ndarray, np.ndarray | None]:
    """Deterministic rollouts (N_traj, pred_len, 2) and, if n_samples, sampled ones
    (n_samples, N_traj, pred_len, 2), in the WindowSet's trajectory order."""
    obs_len, pred_len, dt = int(windows.obs_len), int(windows.pred_len), float(windows.dt)
    N = windows.positions.shape[0]
    det = np.zeros((N, pred_len, 2), dtype=np.float32)
    samples = np.zeros((n_samples, N, pred_len, 2), dtype=np.float32) if n_samples else None
    gen = torch.Generator(device=device).manual_seed(int(seed))
    tile = max(1, n_samples)
    for ids in size_sorted_batches(windows, batch_windows, max_pairs):
        b = make_batch(windows, ids)
        obs = b.positions[:, :obs_len].to(device)  # the future frames never leave this function
        pairs = b.pairs.to(device)
        res = rollout(model, obs, pairs, scorer, obs_len, pred_len, dt)
        det[b.rows] = res.predictions.cpu().numpy()
        if samples is not None and res.covariances is not None and model.config.sampling == "trajectory":
            # the improved model's draws are offsets around this very rollout: no second rollout; drawn
            # per sub-batch as below, so the random stream (and every sample) is the one it always was
            start = 0
            for sub in np.array_split(np.arange(len(ids)), max(1, math.ceil(len(ids) * tile / batch_windows))):
                if sub.size == 0:
                    continue
                n_rows = int(sum(windows.window_start[w + 1] - windows.window_start[w] for w in ids[sub]))
                rows = slice(start, start + n_rows)
                s = draw_trajectories(res.predictions[rows], res.covariances[rows], n_samples, gen)
                samples[:, b.rows[rows]] = s.cpu().numpy()
                start += n_rows
        elif samples is not None:
            # the sampled rollout tiles the batch n_samples times: split it to bound memory
            for sub in np.array_split(np.arange(len(ids)), max(1, math.ceil(len(ids) * tile / batch_windows))):
                if sub.size == 0:
                    continue
                sb = make_batch(windows, ids[sub])
                s = sample_rollouts(model, sb.positions[:, :obs_len].to(device), sb.pairs.to(device), scorer,
                                    n_samples, gen, obs_len, pred_len, dt)
                samples[:, sb.rows] = s.cpu().numpy()
    return det, samples


# ----------------------------------------------------------------------------------------------
# public API


def evaluate(model: SocialLSTM, test_set: Any, scorer: Any = None, n_samples: int = 20, seed: int = 0,
             batch_windows: int = 256, max_pairs: int = 400_000, device: str = "cpu") -> dict[str, Any]:
    """ADE/FDE (m) of the deterministic rollout (Gaussian mean), best-of-n_samples sampled ADE/FDE
    (a second, labelled figure), alone and Col-I figures, counts and a per-file breakdown: the model's
    part of the evaluation record (:func:`predictor.evaluation.model_metrics`, the one implementation)."""
    from predictor.evaluation import model_metrics

    return model_metrics(model, test_set, scorer, n_samples=n_samples, seed=seed, batch_windows=batch_windows,
                         max_pairs=max_pairs, device=device)


def train(model_cfg: ModelConfig, train_cfg: TrainConfig, train_set: Any, val_set: Any, scorer: Any,
          run_dir: str | os.PathLike, resume: bool = False,
          logger: logging.Logger | Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Train for ``train_cfg.epochs`` epochs (continuing from ``last.pt`` if ``resume``); returns the
    history, one dict per epoch with the fields of metrics.csv."""
    if train_cfg.num_threads:
        torch.set_num_threads(int(train_cfg.num_threads))
    device = train_cfg.device
    run_dir = Path(run_dir)
    ckpt_dir = Path(train_cfg.checkpoint_dir)
    ckpt_dir = ckpt_dir if ckpt_dir.is_absolute() else run_dir / ckpt_dir
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    last_path, best_path, csv_path = ckpt_dir / "last.pt", ckpt_dir / "best.pt", run_dir / "metrics.csv"
    T = int(train_set.positions.shape[1])
    if train_cfg.loss_from_frame > T - 1:
        raise ValueError(f"train.loss_from_frame={train_cfg.loss_from_frame} must be <= {T - 1}")

    stepwise = model_cfg.stepwise_frames
    if train_cfg.loss == "rollout" and not stepwise:
        raise ValueError("train.loss=rollout runs the improved model's rollout: it needs predictor.frame=local "
                         "or predictor.cv_residual=true (see conf/recipe/improved.yaml)")
    seed_everything(train_cfg.seed)
    model = build_model(model_cfg, device)
    if train_cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(model.parameters(), lr=train_cfg.lr, weight_decay=train_cfg.weight_decay)
    else:
        opt = torch.optim.RMSprop(model.parameters(), lr=train_cfg.lr, alpha=train_cfg.rmsprop_alpha)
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

    cache = train_cfg.attention_cache_dir
    if model_cfg.uses_attention and scorer is None:
        raise ValueError(f"predictor.fusion={model_cfg.fusion!r} needs a scorer")
    # the improved model calls the scorer inside its rollout (its own frames and initial headings)
    train_att = None if stepwise else _attention_for(model_cfg, scorer, train_set, cache)
    val_att = None if stepwise else _attention_for(model_cfg, scorer, val_set, cache)
    obs_len, pred_len, dt = int(train_set.obs_len), int(train_set.pred_len), float(train_set.dt)

    def checkpoint(epoch: int) -> dict[str, Any]:
        return {"format_version": CHECKPOINT_VERSION, "model_config": model_cfg.to_dict(),
                "train_config": train_cfg.to_dict(), "model": model.state_dict(), "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(), "epoch": epoch, "history": history, "rng": rng_state(),
                "best_val_ade": best_ade, "scorer_fingerprint": fingerprint,
                "scorer_source": getattr(scorer, "source", None) if fingerprint is not None else None}

    F = train_cfg.loss_from_frame
    for epoch in range(start_epoch, train_cfg.epochs):
        t0 = time.perf_counter()
        model.train()
        order = np.random.default_rng([train_cfg.seed, epoch]).permutation(len(train_set))
        if stepwise:  # batches of similar-sized windows: the in-rollout scorer's cost is the padded size
            batches = size_bucketed_batches(train_set, order, train_cfg.batch_windows,
                                            np.random.default_rng([train_cfg.seed, epoch, 2]))
        else:
            batches = [order[k:k + train_cfg.batch_windows] for k in range(0, len(order), train_cfg.batch_windows)]
        aug_rng = np.random.default_rng([train_cfg.seed, epoch, 1])
        total, count = 0.0, 0
        for k, ids in enumerate(tqdm(batches, desc=f"epoch {epoch + 1}/{train_cfg.epochs}", unit="batch",
                                     leave=False, disable=not train_cfg.progress_bar, mininterval=2.0,
                                     dynamic_ncols=True)):
            b = make_batch(train_set, ids, train_att)
            pos = b.positions.to(device)
            if stepwise:
                if train_cfg.augment != "none":
                    pos = augment_windows(pos, b.pairs, aug_rng, train_cfg.augment)
                loss, _ = rollout_loss(model, pos, b.pairs.to(device), scorer, obs_len, pred_len, dt,
                                       teacher_forcing=train_cfg.loss == "teacher_forced_nll",
                                       nll_weight=train_cfg.nll_weight, fde_weight=train_cfg.fde_weight,
                                       reflect_average=None if train_cfg.mirror_in_training else False)
            else:
                raw = model(pos, b.pairs.to(device), None if b.attention is None else b.attention.to(device))
                loss = sequence_nll(model, raw, pos, F)
            if not torch.isfinite(loss):
                raise TrainingDivergedError(
                    f"non-finite training loss {float(loss.detach())} at epoch {epoch + 1}, batch "
                    f"{k}; last good checkpoint kept at {last_path if last_path.exists() else '(none yet)'}")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            norm = torch.nn.utils.clip_grad_norm_(model.parameters(), train_cfg.grad_clip)
            if not torch.isfinite(norm):
                raise TrainingDivergedError(
                    f"non-finite gradient norm {float(norm)} at epoch {epoch + 1}, batch "
                    f"{k}; last good checkpoint kept at "
                    f"{last_path if last_path.exists() else '(none yet)'}")
            opt.step()
            sched.step()
            n = pos.shape[0] * (pos.shape[1] - F)
            total += float(loss.detach()) * n
            count += n
        train_loss = total / max(count, 1)
        det, _ = predict(model, val_set, scorer, train_cfg.eval_batch_windows, train_cfg.eval_max_pairs, 0,
                         device=device)
        truth = val_set.positions[:, val_set.obs_len:]
        val_ade, val_fde = metrics.ade(det, truth), metrics.fde(det, truth)
        if stepwise:  # the mean part of the rollout loss, on the deterministic validation rollout
            val_loss = val_ade + train_cfg.fde_weight * val_fde
        else:
            val_loss = teacher_forced_loss(model, val_set, val_att, train_cfg.eval_batch_windows, F, device)
        record = {"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss,
                  "val_ade": val_ade, "val_fde": val_fde, "seconds": time.perf_counter() - t0}
        if not all(math.isfinite(record[k]) for k in ("train_loss", "val_loss")):
            raise TrainingDivergedError(f"non-finite loss at epoch {epoch + 1}: {record}; last good checkpoint "
                                        f"kept at {last_path if last_path.exists() else '(none yet)'}")
        history.append(record)
        improved = record["val_ade"] < best_ade
        if improved:
            best_ade = record["val_ade"]
        ckpt = checkpoint(epoch + 1)
        if improved:  # best.pt first: a kill between the two writes never leaves a last.pt whose
            atomic_torch_save(ckpt, best_path)  # best_val_ade names a best.pt that was not written
        atomic_torch_save(ckpt, last_path)
        _append_metrics(csv_path, record)
        _emit(logger, record)
        if train_cfg.patience and _epochs_since_best(history) >= train_cfg.patience:
            _emit(logger, {"early_stop": f"no better validation ADE for {train_cfg.patience} epochs",
                           "stopped_after_epoch": epoch + 1})
            break
    return history
