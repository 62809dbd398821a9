"""Training loop: loss decreases, checkpoints (atomic, weights_only), resume, divergence, evaluate."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from _stage2_synth import synthetic_windows

from attention_rl.scorer import random_scorer
from predictor.evaluation.record import model_metrics
from predictor.model.network import ModelConfig
from predictor.training.checkpoint import load_checkpoint
from predictor.training.config import TrainConfig
from predictor.training.loop import TrainingDivergedError, train


@pytest.fixture(scope="module")
def data():
    train_set = synthetic_windows([3, 4, 2, 5, 3, 4, 2, 3] * 2, seed=0)
    val_set = synthetic_windows([3, 2, 4], seed=1)
    return train_set, val_set


@pytest.fixture(scope="module")
def scorer():
    return random_scorer(1)


def _cfg(tmp_path, **kw) -> TrainConfig:
    base = dict(epochs=2, batch_windows=4, seed=3, num_threads=1, attention_cache_dir=str(tmp_path / "cache"), eval_batch_windows=8)
    base.update(kw)
    return TrainConfig(**base)


def test_tiny_training_decreases_the_loss(tmp_path, data, scorer):
    """Training takes the NLL well below its first epoch's, on the training and the validation windows.
    The best later epoch counts, not the last: this tiny NLL training spikes from epoch to epoch (of six
    seeds, one ended with a training loss above its first epoch's, another with a validation NLL of 20.9),
    so the last epoch is a coin that round-off can flip. The best later epoch was at least 1.3 nats below
    the first, on both, for each of the six seeds (0.5 asked)."""
    train_set, val_set = data
    hist = train(ModelConfig(fusion="embed", dropout=0.0), _cfg(tmp_path, epochs=6), train_set, val_set, scorer,
                 tmp_path / "run")
    losses = [h["train_loss"] for h in hist]
    val_losses = [h["val_loss"] for h in hist]
    assert len(hist) == 6 and all(np.isfinite(losses))
    assert min(losses[1:]) < losses[0] - 0.5
    assert min(val_losses[1:]) < val_losses[0] - 0.5
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert [int(r["epoch"]) for r in rows] == list(range(1, 7))
    assert set(rows[0]) == {"epoch", "train_loss", "val_loss", "val_ade", "val_fde", "val_col", "seconds"}
    # attention cache written and reused
    assert list((tmp_path / "cache").glob("attention_*.pt"))


def test_checkpoints_are_plain_and_resume_continues_identically(tmp_path, data, scorer):
    train_set, val_set = data
    mcfg = ModelConfig(fusion="weighted")  # dropout on: the torch RNG state must be restored too
    full = train(mcfg, _cfg(tmp_path, epochs=3), train_set, val_set, scorer, tmp_path / "full")
    part = train(mcfg, _cfg(tmp_path, epochs=1), train_set, val_set, scorer, tmp_path / "part")
    resumed = train(mcfg, _cfg(tmp_path, epochs=3), train_set, val_set, scorer, tmp_path / "part", resume=True)
    assert len(part) == 1 and len(resumed) == 3
    keys = ("train_loss", "val_loss", "val_ade", "val_fde")
    for a, b in zip(full, resumed):
        assert a["epoch"] == b["epoch"]
        for k in keys:
            assert a[k] == pytest.approx(b[k], rel=1e-6, abs=1e-7), (a["epoch"], k)
    ck_full = torch.load(tmp_path / "full" / "checkpoints" / "last.pt", weights_only=True)
    ck_res = torch.load(tmp_path / "part" / "checkpoints" / "last.pt", weights_only=True)
    assert ck_full["epoch"] == ck_res["epoch"] == 3
    for name, value in ck_full["model"].items():
        assert torch.allclose(value, ck_res["model"][name], atol=1e-6), name
    assert isinstance(ck_full["model_config"], dict) and ck_full["model_config"]["fusion"] == "weighted"
    rows = list(csv.DictReader(open(tmp_path / "part" / "metrics.csv")))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]  # not duplicated
    best = torch.load(tmp_path / "full" / "checkpoints" / "best.pt", weights_only=True)
    assert best["best_val_ade"] == min(h["val_ade"] for h in full)
    model, _ = load_checkpoint(tmp_path / "full" / "checkpoints" / "best.pt")
    assert model.config.fusion == "weighted"
    assert not list((tmp_path / "full" / "checkpoints").glob("*.tmp"))
    # resume with nothing left to do returns the history unchanged
    again = train(mcfg, _cfg(tmp_path, epochs=3), train_set, val_set, scorer, tmp_path / "part", resume=True)
    assert [h["epoch"] for h in again] == [1, 2, 3]
    # a different model config is refused
    with pytest.raises(ValueError, match="model config"):
        train(ModelConfig(fusion="embed"), _cfg(tmp_path, epochs=4), train_set, val_set, scorer,
              tmp_path / "part", resume=True)


def test_non_finite_loss_stops_and_keeps_last_good_checkpoint(tmp_path, data):
    train_set, val_set = data
    mcfg = ModelConfig(fusion="none")
    train(mcfg, _cfg(tmp_path, epochs=1), train_set, val_set, None, tmp_path / "run")
    path = tmp_path / "run" / "checkpoints" / "last.pt"
    before = path.read_bytes()
    bad = train_set.subset(np.arange(len(train_set)))
    bad.positions[3, 10] = 1e38  # a displacement of 1e38 m: the NLL overflows
    with pytest.raises(TrainingDivergedError, match="non-finite"):
        train(mcfg, _cfg(tmp_path, epochs=2), bad, val_set, None, tmp_path / "run", resume=True)
    assert path.read_bytes() == before
    assert torch.load(path, weights_only=True)["epoch"] == 1


def test_evaluate_reports_deterministic_and_best_of_k(tmp_path, data, scorer):
    train_set, val_set = data
    train(ModelConfig(fusion="embed"), _cfg(tmp_path, epochs=1), train_set, val_set, scorer, tmp_path / "run")
    model, _ = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    out = model_metrics(model, val_set, scorer, n_samples=20, seed=0)
    assert out["n_windows"] == 3 and out["n_trajectories"] == 9
    for key in ("ade", "fde", "ade_best_of_20", "fde_best_of_20"):
        assert np.isfinite(out[key]) and out[key] >= 0
    assert out["ade_best_of_20"] <= out["ade"] * 1.5
    assert set(out["per_file"]) == {"synth0", "synth1"}
    assert sum(v["n_trajectories"] for v in out["per_file"].values()) == 9
    again = model_metrics(model, val_set, scorer, n_samples=20, seed=0)
    assert again["ade_best_of_20"] == out["ade_best_of_20"]  # seeded


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="train.lr"):
        TrainConfig(lr=0)
    with pytest.raises(ValueError, match="train.batch_windows"):
        TrainConfig(batch_windows=0)
    with pytest.raises(ValueError, match="unknown fields"):
        TrainConfig.from_dict({"lr": 0.1, "bogus": 1})
