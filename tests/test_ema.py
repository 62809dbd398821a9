"""``train.ema_decay``: validation and best.pt on an exponential moving average of the weights."""

from __future__ import annotations

import pytest
import torch
from _stage2_synth import assert_resumes_identically, synthetic_windows

from predictor.model.network import ModelConfig
from predictor.training.checkpoint import load_checkpoint
from predictor.training.config import TrainConfig
from predictor.training.loop import train

IMPROVED = dict(frame="local", cv_residual=True, reflect_average=True, still_speed=0.05, still_rule="cv")


def _config(**extra) -> TrainConfig:
    return TrainConfig(epochs=3, batch_windows=2, seed=1, num_threads=1, attention_cache_dir=None,
                       optimizer="adamw", lr=0.003, schedule="cosine", warmup_steps=2, loss="rollout",
                       augment="reflect", mirror_in_training=False, **extra)


@pytest.fixture(scope="module")
def sets():
    return synthetic_windows([3, 4, 2, 5, 3, 4], seed=0), synthetic_windows([3, 2], seed=1)


def test_the_checkpoint_holds_the_average_of_every_step_and_the_trained_weights(tmp_path, sets) -> None:
    """The EMA is recomputed here from the trained weights of each step (a hook on the optimizer) and
    compared with what the checkpoint holds as ``model``; ``trained_model`` is the last step's weights."""
    train_set, val_set = sets
    decay = 0.9
    steps: list[dict[str, torch.Tensor]] = []
    original_step = torch.optim.AdamW.step

    def recording_step(self, *args, **kwargs):
        out = original_step(self, *args, **kwargs)
        steps.append({str(k): p.detach().clone() for k, p in enumerate(self.param_groups[0]["params"])})
        return out

    mcfg = ModelConfig(fusion="none", dropout=0.1, **IMPROVED)
    torch.optim.AdamW.step = recording_step
    try:
        train(mcfg, _config(ema_decay=decay), train_set, val_set, None, tmp_path)
    finally:
        torch.optim.AdamW.step = original_step
    _, ckpt = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert ckpt["ema_updates"] == len(steps) == 9  # 3 batches x 3 epochs
    reference = {k: v.clone() for k, v in steps[0].items()}  # the first update copies, then lerp by 1 - decay
    for step in steps[1:]:
        for k in reference:
            reference[k] = decay * reference[k] + (1 - decay) * step[k]
    averaged = list(ckpt["model"].values())
    trained = list(ckpt["trained_model"].values())
    assert len(averaged) == len(reference)
    for k, ref in reference.items():
        assert torch.allclose(averaged[int(k)], ref, atol=1e-6)
        assert torch.equal(trained[int(k)], steps[-1][k])
    assert any(not torch.allclose(a, t) for a, t in zip(averaged, trained))  # the two differ


def test_without_ema_the_checkpoint_is_as_before(tmp_path, sets) -> None:
    train_set, val_set = sets
    mcfg = ModelConfig(fusion="none", dropout=0.1, **IMPROVED)
    train(mcfg, _config(), train_set, val_set, None, tmp_path)
    _, ckpt = load_checkpoint(tmp_path / "checkpoints" / "last.pt")
    assert "trained_model" not in ckpt and "ema_updates" not in ckpt


def test_ema_training_resumes_identically_after_a_crash(tmp_path, sets) -> None:
    train_set, val_set = sets
    mcfg = ModelConfig(fusion="none", dropout=0.1, **IMPROVED)
    assert_resumes_identically(mcfg, _config(ema_decay=0.8), train_set, val_set, tmp_path)
    _, one = load_checkpoint(tmp_path / "full" / "checkpoints" / "last.pt")
    _, two = load_checkpoint(tmp_path / "part" / "checkpoints" / "last.pt")
    assert one["ema_updates"] == two["ema_updates"]
    for key in one["model"]:
        assert torch.allclose(one["model"][key], two["model"][key], atol=1e-6)
    # resuming with the other setting is refused, by name
    with pytest.raises(ValueError, match="ema_decay"):
        train(mcfg, _config(), train_set, val_set, None, tmp_path / "part", resume=True)


@pytest.mark.parametrize("bad", [-0.1, 1.0, 1.5, True, "0.9", float("nan")])
def test_bad_decay_is_refused_by_key(bad) -> None:
    with pytest.raises(ValueError, match="train.ema_decay"):
        TrainConfig(ema_decay=bad)
