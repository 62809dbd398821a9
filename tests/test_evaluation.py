"""predictor.evaluation.record: the metrics.json record (alone, Col-I, baselines) built once for every command."""
from __future__ import annotations

import numpy as np
import torch
from _stage2_synth import synthetic_windows

from attention_rl.scorer import random_scorer
from predictor.evaluation import metrics
from predictor.evaluation.baselines import constant_velocity
from predictor.evaluation.record import alone, evaluation_record
from predictor.model.network import ModelConfig
from predictor.model.rollout import predict
from predictor.training.checkpoint import build_model


def _windows():
    return synthetic_windows([3, 1, 4, 2, 5, 3], seed=1)


def test_alone_puts_every_trajectory_in_its_own_window():
    windows = _windows()
    solo = alone(windows)
    assert len(solo) == windows.n_trajectories and np.all(np.diff(solo.window_start) == 1)
    np.testing.assert_array_equal(solo.positions, windows.positions)
    np.testing.assert_array_equal(solo.traj_file_stem, windows.traj_file_stem)
    np.testing.assert_array_equal(solo.ped_ids, windows.ped_ids)


def test_alone_equals_together_exactly_when_the_social_paths_are_zero():
    windows = _windows()
    torch.manual_seed(0)
    scorer = random_scorer(0)
    model = build_model(ModelConfig(fusion="embed", dropout=0.0)).eval()
    record = evaluation_record(model, windows, scorer, n_samples=3, seed=0)
    assert abs(record["ade"] - record["ade_alone"]) > 1e-4  # random social/attention weights matter
    with torch.no_grad():
        model.social_embedding.weight.zero_()
        model.attention_embedding.weight.zero_()
    record = evaluation_record(model, windows, scorer, n_samples=3, seed=0)
    assert abs(record["ade"] - record["ade_alone"]) < 1e-6 and abs(record["fde"] - record["fde_alone"]) < 1e-6
    for row in record["per_file"].values():
        assert abs(row["ade"] - row["ade_alone"]) < 1e-6


def test_record_collisions_and_baselines_use_the_same_windows():
    windows = _windows()
    model = build_model(ModelConfig(fusion="none", dropout=0.0)).eval()
    record = evaluation_record(model, windows, None, n_samples=2, seed=0)
    det, _ = predict(model, windows, None)
    assert record["col_pred"] == metrics.collision_rate(det, windows.window_start)
    cv = constant_velocity(windows.observed(), windows.pred_len)
    assert record["baselines"]["constant_velocity"]["col_pred"] == metrics.collision_rate(cv, windows.window_start)
    assert record["baselines"]["constant_velocity"]["ade"] == metrics.ade(cv, windows.future())
    assert record["col_gt"] == metrics.collision_rate(windows.future(), windows.window_start)
    assert record["ade_best_of_20"] is None and "ade_best_of_2" in record
    assert set(evaluation_record(None, windows)) == {"baselines", "col_gt"}
