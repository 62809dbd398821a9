"""Nothing of a window's 12 future frames reaches the model, the scorer or the features at test time.

Each test runs the rollout twice, once on the true windows and once with the 12 future frames
replaced by noise, huge values or NaN, and requires every output (predictions, the positions
fed back, velocities, headings, scorer features, scorer weights, the scorer's raw inputs) to be
bitwise equal. A control corrupts one observed frame and requires the predictions to change.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _stage2_synth import synthetic_windows

from attention_rl.scorer import random_scorer
from predictor.model.batching import make_batch
from predictor.model.network import FUSIONS, ModelConfig, SocialLSTM
from predictor.model.rollout import predict, rollout, sample_rollouts

OBS = 8


class SpyScorer:
    """Wraps a FrozenScorer and records every input it is given."""

    def __init__(self, inner):
        self.inner, self.spec, self.calls = inner, inner.spec, []

    def attention(self, positions, velocities, present, radii=None, headings=None, **kw):
        self.calls.append(tuple(None if x is None else torch.as_tensor(x).clone()
                                for x in (positions, velocities, present, radii, headings)))
        return self.inner.attention(positions, velocities, present, radii=radii, headings=headings, **kw)

    def crowd(self, positions, velocities, present, radii=None, headings=None):
        self.calls.append(tuple(None if x is None else torch.as_tensor(x).clone()
                                for x in (positions, velocities, present, radii, headings)))
        return self.inner.crowd(positions, velocities, present, radii=radii, headings=headings)


def _corruptions(positions: np.ndarray) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    out = {}
    noisy = positions.copy()
    noisy[:, OBS:] = rng.normal(0, 50, size=noisy[:, OBS:].shape)
    out["noise"] = noisy
    huge = positions.copy()
    huge[:, OBS:] = 1e30
    out["huge"] = huge
    nan = positions.copy()
    nan[:, OBS:] = np.nan
    out["nan"] = nan
    return out


def _bitwise_equal(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and a.dtype == b.dtype and bool(torch.equal(
        torch.nan_to_num(a.view(torch.int32) if a.dtype == torch.float32 else a),
        torch.nan_to_num(b.view(torch.int32) if b.dtype == torch.float32 else b)))


@pytest.fixture(scope="module")
def windows():
    return synthetic_windows([3, 6, 2, 5], seed=11, area=4.0)


# every fusion with each recipe that has it (fusion=crowd: the improved rollout only)
RECIPE_FUSIONS = [(f, r) for r in ("paper", "improved") for f in FUSIONS if not (f == "crowd" and r == "paper")]
IMPROVED = dict(frame="local", cv_residual=True, reflect_average=True, still_speed=0.05)


def _model(fusion, recipe="paper"):
    torch.manual_seed(0)
    if recipe == "paper":
        return SocialLSTM(ModelConfig(fusion=fusion))
    model = SocialLSTM(ModelConfig(fusion=fusion, **IMPROVED))
    with torch.no_grad():  # a residual far from zero (an untrained improved model is plain CV)
        model.output.weight.normal_(0.0, 0.1)
        model.output.bias.normal_(0.0, 0.1)
    return model


@pytest.mark.parametrize(("fusion", "recipe"), RECIPE_FUSIONS)
def test_rollout_ignores_future_frames(fusion, recipe, windows):
    model = _model(fusion, recipe)
    use = fusion != "none"
    batch = make_batch(windows, np.arange(len(windows)))

    def run(positions):
        spy = SpyScorer(random_scorer(7)) if use else None
        res = rollout(model, torch.from_numpy(positions), batch.pairs, spy, OBS, 12, 0.4, inspect=True)
        return res, spy

    ref, ref_spy = run(windows.positions[batch.rows])
    assert torch.isfinite(ref.predictions).all()
    for name, corrupted in _corruptions(windows.positions[batch.rows]).items():
        res, spy = run(corrupted)
        assert _bitwise_equal(ref.predictions, res.predictions), name
        assert _bitwise_equal(ref.inputs, res.inputs), name
        assert _bitwise_equal(ref.attention, res.attention), name
        assert _bitwise_equal(ref.velocities, res.velocities), name
        assert _bitwise_equal(ref.headings, res.headings), name
        assert len(ref.features) == len(res.features) == (12 if use else 0)
        for fa, fb in zip(ref.features, res.features):
            for key, value in fa.to_dict().items():
                assert _bitwise_equal(value, fb.to_dict()[key]), (name, key)
        if use:
            assert len(spy.calls) == len(ref_spy.calls) == 12  # 1 call for the observed frames + 11 steps
            for ca, cb in zip(ref_spy.calls, spy.calls):
                for xa, xb in zip(ca, cb):
                    assert _bitwise_equal(xa, xb), name
    # the fed-back positions of the predicted steps are the model's own predictions
    assert torch.equal(ref.inputs[:, OBS:], ref.predictions[:, :-1])

    # control: the comparison is not vacuous, the observed frames do matter
    changed = windows.positions[batch.rows].copy()
    changed[:, OBS - 1] += 0.5
    res, _ = run(changed)
    assert not torch.equal(ref.predictions, res.predictions)


@pytest.mark.parametrize("recipe", ["paper", "improved"])
def test_rollout_with_nearest_k_attention_ignores_future_frames(recipe, windows):
    """Who is among a target's k nearest is decided on the frame being scored: predicted positions in
    the predicted steps, never the truth of the future."""
    model = _model("embed", recipe)
    batch = make_batch(windows, np.arange(len(windows)))
    scorer = random_scorer(7).restrict(2)
    ref = rollout(model, torch.from_numpy(windows.positions[batch.rows]), batch.pairs, scorer, OBS, 12, 0.4)
    for name, corrupted in _corruptions(windows.positions[batch.rows]).items():
        res = rollout(model, torch.from_numpy(corrupted), batch.pairs, scorer, OBS, 12, 0.4)
        assert _bitwise_equal(ref.predictions, res.predictions), name
        assert _bitwise_equal(ref.attention, res.attention), name
    per_target = torch.zeros(ref.attention.shape[0], batch.pairs.n_peds).index_add_(
        1, batch.pairs.i, (ref.attention > 0).float())
    assert per_target.max() == 2  # the limit acts: at most 2 weights per target (windows hold up to 6)


@pytest.mark.parametrize(("fusion", "recipe"), RECIPE_FUSIONS)
def test_sampled_rollouts_ignore_future_frames(fusion, recipe, windows):
    model = _model(fusion, recipe)
    scorer = random_scorer(7) if fusion != "none" else None
    batch = make_batch(windows, np.arange(len(windows)))
    outs = []
    for positions in (windows.positions[batch.rows], _corruptions(windows.positions[batch.rows])["huge"]):
        gen = torch.Generator().manual_seed(4)
        outs.append(sample_rollouts(model, torch.from_numpy(positions), batch.pairs, scorer, 5, gen, OBS, 12, 0.4))
    assert outs[0].shape == (5, windows.n_trajectories, 12, 2)
    assert _bitwise_equal(outs[0], outs[1])
    assert not torch.equal(outs[0][0], outs[0][1])  # samples differ from each other


@pytest.mark.parametrize("recipe", ["paper", "improved"])
@pytest.mark.parametrize("fusion", ["embed", "none"])
def test_evaluation_path_ignores_future_frames(fusion, recipe, windows):
    """predict() (used by evaluate and validation) on a WindowSet whose futures are NaN."""
    _assert_predict_ignores_future(_model(fusion, recipe), windows, random_scorer(7) if fusion != "none" else None)


def test_evaluation_path_with_the_input_filter_ignores_future_frames(windows):
    """The filter for hand-clicked tracks (predictor.model.denoise) on jittered scenes: it fires, and reads no
    future frame."""
    jittered = windows.subset(np.arange(len(windows)))
    rng = np.random.default_rng(3)
    jittered.positions[:, :OBS] += rng.normal(0, 0.05, size=jittered.positions[:, :OBS].shape).astype(np.float32)
    torch.manual_seed(0)
    model = SocialLSTM(ModelConfig(fusion="none", frame="local", cv_residual=True, denoise_last=5))
    filtered = _assert_predict_ignores_future(model, jittered, None)
    raw, _ = predict(model, jittered, None, batch_windows=2, denoise=False)
    assert not np.allclose(raw, filtered)  # the gate fired on the jittered scenes


def _assert_predict_ignores_future(model, windows, scorer) -> np.ndarray:
    """predict() on ``windows`` and on a copy whose futures are NaN: bit-identical means and samples."""
    corrupted = windows.subset(np.arange(len(windows)))
    corrupted.positions[:, OBS:] = np.nan
    det_a, samp_a = predict(model, windows, scorer, batch_windows=2, n_samples=3, seed=1)
    det_b, samp_b = predict(model, corrupted, scorer, batch_windows=2, n_samples=3, seed=1)
    assert np.isfinite(det_a).all()
    assert np.array_equal(det_a.view(np.int32), det_b.view(np.int32))
    assert np.array_equal(samp_a.view(np.int32), samp_b.view(np.int32))
    return det_a
