"""predictor.track_roughness: each target's observed RMS acceleration in its step input (the model can tell a
jittering clicked track from a smooth one). Reference values, invariance, what reaches the model, bad values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from predictor.model.improved import local_rollout, observed_roughness, rollout_loss
from predictor.model.network import ModelConfig, PairIndex, SocialLSTM
from predictor.training.checkpoint import CHECKPOINT_VERSION, load_checkpoint

ROUGH = dict(fusion="none", frame="local", cv_residual=True, reflect_average=True, social_motion=True,
             still_speed=0.05, track_roughness=True)
DT = 0.4


def walkers(n: int = 4, frames: int = 20, seed: int = 0, jitter: float = 0.0) -> torch.Tensor:
    """Walkers on parallel lanes 0.8 m apart at 1.0-1.4 m/s, with Gaussian jitter of ``jitter`` m per axis."""
    g = torch.Generator().manual_seed(seed)
    speed = 1.0 + 0.4 * torch.rand(n, 1, generator=g, dtype=torch.float64)
    t = torch.arange(frames, dtype=torch.float64)[None] * DT
    pos = torch.stack((speed * t, 0.8 * torch.arange(n, dtype=torch.float64)[:, None].expand(n, frames)), -1)
    return pos + jitter * torch.randn(n, frames, 2, generator=g, dtype=torch.float64)


def model_with_roughness(seed: int = 0) -> SocialLSTM:
    """A model whose residual rows are not zero (an untrained one predicts CV whatever its input)."""
    torch.manual_seed(seed)
    model = SocialLSTM(ModelConfig(**ROUGH)).double().eval()
    with torch.no_grad():
        model.output.weight.normal_(0.0, 0.1)
    return model


def test_roughness_reference_values():
    straight = walkers(jitter=0.0)[:, :8]
    assert torch.allclose(observed_roughness(straight, DT), torch.zeros(4, dtype=torch.float64), atol=1e-12)
    # a zigzag of amplitude a across the heading: every second difference is 4a, so the RMS acceleration is 4a/dt^2
    a = 0.02
    zigzag = straight.clone()
    zigzag[..., 1] += a * torch.tensor([(-1.0) ** t for t in range(8)], dtype=torch.float64)
    assert torch.allclose(observed_roughness(zigzag, DT), torch.full((4,), 4 * a / DT**2, dtype=torch.float64))
    # independent reference on random tracks: numpy's second difference
    x = np.random.default_rng(3).normal(size=(5, 8, 2))
    ref = np.sqrt((np.diff(x, n=2, axis=1) ** 2).sum(-1).mean(1)) / DT**2
    np.testing.assert_allclose(observed_roughness(torch.as_tensor(x), DT).numpy(), ref, rtol=1e-12)
    assert torch.equal(observed_roughness(torch.zeros(3, 2, 2), DT), torch.zeros(3))  # two frames: no acceleration


def test_noise_of_known_spread_adds_the_expected_roughness():
    """Gaussian noise of std s per axis on a straight track: E|second difference|^2 = 2 axes x 6 s^2."""
    s = 0.015
    noisy = walkers(n=4000, jitter=s, seed=7)[:, :8]
    mean_square = float((observed_roughness(noisy, DT) ** 2).mean()) * DT**4
    assert mean_square == pytest.approx(12 * s**2, rel=0.05)


def test_roughness_is_invariant_to_rotation_reflection_and_shift():
    x = walkers(jitter=0.03, seed=2)[:, :8]
    theta = 0.9
    rot = torch.tensor([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]], dtype=torch.float64)
    ref = torch.diag(torch.tensor([1.0, -1.0], dtype=torch.float64))
    base = observed_roughness(x, DT)
    for A in (rot, ref, rot @ ref):
        assert torch.allclose(observed_roughness(x @ A.T + torch.tensor([4.0, -2.0], dtype=torch.float64), DT), base)


def test_the_rollout_with_roughness_is_equivariant_reads_it_and_never_the_future():
    model = model_with_roughness()
    pairs = PairIndex.from_sizes([4])
    pos = walkers(jitter=0.02, seed=1)
    with torch.no_grad():
        base = local_rollout(model, pos, pairs).predictions
        theta = 2.2
        A = torch.tensor([[math.cos(theta), math.sin(theta)], [math.sin(theta), -math.cos(theta)]],
                         dtype=torch.float64)  # a reflection
        b = torch.tensor([10.0, 3.0], dtype=torch.float64)
        moved = local_rollout(model, pos @ A.T + b, pairs).predictions
        assert (moved - (base @ A.T + b)).abs().max() < 1e-6
        corrupted = pos.clone()
        corrupted[:, 8:] = 1e3 * torch.randn_like(corrupted[:, 8:])
        assert torch.equal(local_rollout(model, corrupted, pairs).predictions, base)
        # the same last observed step, a rougher earlier track: only the roughness input differs for that walker
        rough = pos.clone()
        rough[0, 1:6:2, 1] += 0.05
        assert observed_roughness(rough[:1, :8], DT) > observed_roughness(pos[:1, :8], DT)
        assert not torch.allclose(local_rollout(model, rough, pairs).predictions[0], base[0])
        # the input layer's roughness column is all that is added: zeroed, the model is the one without it
        model.position_embedding.weight[:, 2] = 0.0
        plain = SocialLSTM(ModelConfig(**{**ROUGH, "track_roughness": False})).double().eval()
        state = {k: (v[:, :2] if k == "position_embedding.weight" else v) for k, v in model.state_dict().items()}
        plain.load_state_dict(state)
        np.testing.assert_allclose(local_rollout(model, pos, pairs).predictions.numpy(),
                                   local_rollout(plain, pos, pairs).predictions.numpy(), rtol=0, atol=1e-12)


def test_an_untrained_model_with_roughness_is_constant_velocity_and_trains_its_column():
    torch.manual_seed(0)
    model = SocialLSTM(ModelConfig(**ROUGH)).double()
    pairs = PairIndex.from_sizes([3, 1])
    pos = walkers(jitter=0.02, seed=4)
    with torch.no_grad():
        pred = local_rollout(model.eval(), pos, pairs).predictions
    step = pos[:, 7] - pos[:, 6]
    cv = pos[:, 7:8] + step[:, None] * torch.arange(1, 13, dtype=torch.float64)[None, :, None]
    assert torch.allclose(pred, cv, atol=1e-9)
    model.train()
    loss, _ = rollout_loss(model, pos, pairs, None, 8, 12, DT)
    loss.backward()
    assert float(model.position_embedding.weight.grad[:, 2].abs().sum()) > 0


def test_a_checkpoint_with_roughness_round_trips(tmp_path):
    model = model_with_roughness(seed=3).float()
    path = tmp_path / "rough.pt"
    torch.save({"format_version": CHECKPOINT_VERSION, "model_config": model.config.to_dict(),
                "model": model.state_dict()}, path)
    back = load_checkpoint(path)[0]
    assert back.config.track_roughness and back.position_embedding.weight.shape[1] == 3
    pairs = PairIndex.from_sizes([4])
    pos = walkers(jitter=0.02).float()
    with torch.no_grad():
        assert torch.equal(local_rollout(back.eval(), pos, pairs).predictions,
                           local_rollout(model.eval(), pos, pairs).predictions)


@pytest.mark.parametrize("options, key", [(dict(track_roughness="yes"), "predictor.track_roughness"),
                                          (dict(track_roughness=True, frame="world"), "predictor.track_roughness")])
def test_bad_values_are_refused_by_key(options, key):
    with pytest.raises(ValueError, match=key):
        ModelConfig(**options)


def test_the_step_refuses_a_missing_roughness():
    model = SocialLSTM(ModelConfig(**ROUGH))
    pairs = PairIndex.from_sizes([2])
    motion = torch.zeros(pairs.n_pairs, 4)
    with pytest.raises(ValueError, match="track_roughness"):
        model.step(torch.zeros(2, 2), torch.zeros(2, 2), model.init_state(2), pairs, None, None, motion)
