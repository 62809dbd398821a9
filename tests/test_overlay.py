"""train.overlay_augment (predictor.training.overlay): two real crowds made one denser scene, rigidly, kept apart."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.model.network import PairIndex
from predictor.training.config import TrainConfig
from predictor.training.overlay import overlay_windows

OBS = 8


def crowds(sizes: list[int], seed: int = 0) -> tuple[torch.Tensor, PairIndex]:
    """Windows of walkers on straight lines 3 m apart, each window somewhere else in the world."""
    rng = np.random.default_rng(seed)
    rows = []
    for w, n in enumerate(sizes):
        start = rng.uniform(-50, 50, 2) + np.stack([np.arange(n) * 3.0, np.zeros(n)], -1)
        velocity = rng.normal(0, 0.5, 2)
        t = np.arange(20)[None, :, None] * 0.4
        rows.append(start[:, None, :] + velocity * t)
    return torch.as_tensor(np.concatenate(rows)), PairIndex.from_sizes(sizes)


def distances(x: torch.Tensor) -> torch.Tensor:
    return torch.linalg.vector_norm(x[:, None] - x[None], dim=-1)


def test_probability_zero_leaves_the_batch_as_it_is():
    x, pairs = crowds([2, 3, 1, 2])
    y, new_pairs, done = overlay_windows(x, pairs, np.random.default_rng(0), 0.0, 0.5, 2.0, OBS)
    assert y is x and new_pairs is pairs and done.merged == 0


def test_merged_crowds_are_each_moved_rigidly_and_stay_apart():
    sizes = [2, 3, 1, 2, 2, 1]
    x, pairs = crowds(sizes)
    y, new_pairs, done = overlay_windows(x, pairs, np.random.default_rng(3), 1.0, 0.5, 2.0, OBS, tries=50)
    assert done.windows == 6 and done.merged == 3 and done.refused == 0
    assert new_pairs.n_windows == 3 and new_pairs.n_peds == x.shape[0]
    # every original walker is in the output once, each original crowd only rotated and moved: its own
    # pairwise distances at every frame are unchanged, and it sits whole inside one new window
    originals = [x[int(pairs.offsets[w]):int(pairs.offsets[w + 1])] for w in range(6)]
    used = set()
    for w in range(new_pairs.n_windows):
        scene = y[int(new_pairs.offsets[w]):int(new_pairs.offsets[w + 1])]
        start, found = 0, []
        while start < scene.shape[0]:
            match = next(k for k, c in enumerate(originals) if k not in used and c.shape[0] <= scene.shape[0] - start
                         and torch.allclose(distances(scene[start:start + c.shape[0]].transpose(0, 1)),
                                            distances(c.transpose(0, 1)), atol=1e-9))
            used.add(match)
            found.append(scene[start:start + originals[match].shape[0]])
            start += originals[match].shape[0]
        assert len(found) == 2
        gap = torch.linalg.vector_norm(found[0][:, None] - found[1][None], dim=-1).min()
        assert gap >= 0.5
        # the second crowd's centre at the last observed frame lies within the spread of the first's
        centre_gap = torch.linalg.vector_norm(found[0][:, OBS - 1].mean(0) - found[1][:, OBS - 1].mean(0))
        assert centre_gap <= 2.0 + 1e-9
    assert used == set(range(6))


def test_crowds_that_cannot_keep_the_clearance_stay_apart_and_are_counted():
    x, pairs = crowds([3, 3, 3, 3, 1])
    y, new_pairs, done = overlay_windows(x, pairs, np.random.default_rng(0), 1.0, 100.0, 2.0, OBS)
    assert done.merged == 0 and done.refused == 2 and torch.equal(y, x) and new_pairs.n_windows == 5


def test_the_overlay_is_a_function_of_the_seed():
    x, pairs = crowds([2, 2, 3, 1])
    a = overlay_windows(x, pairs, np.random.default_rng([1, 0, 4]), 0.5, 0.5, 2.0, OBS)
    b = overlay_windows(x, pairs, np.random.default_rng([1, 0, 4]), 0.5, 0.5, 2.0, OBS)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1].offsets, b[1].offsets)


@pytest.mark.parametrize("key,value", [("overlay_augment", 1.5), ("overlay_augment", -0.1), ("overlay_augment", True),
                                       ("overlay_clearance", -1.0), ("overlay_spread", "2")])
def test_bad_values_are_refused_by_key(key, value):
    with pytest.raises(ValueError, match=f"train.{key}"):
        TrainConfig(**{key: value}, loss="rollout")


def test_it_needs_the_rollout_loss():
    with pytest.raises(ValueError, match="train.loss=rollout"):
        TrainConfig(overlay_augment=0.5)


def test_training_with_overlays_runs_counts_them_and_is_seeded(tmp_path):
    """The loop's batches with overlaid windows (a fine-tuned crowd model: the scorer runs on the merged scenes
    too) train, each epoch records how many pairs were merged, and the same seed gives the same run."""
    from _stage2_synth import train_tiny_crowd_models

    runs = train_tiny_crowd_models(tmp_path, overlay_augment=1.0, overlay_clearance=0.0)
    assert all(h["overlaid"] == 4 and h["overlay_refused"] == 0 for h in runs[0])  # 8 windows, all paired
    assert all(np.isfinite(h["train_loss"]) for h in runs[0])
    assert [h["train_loss"] for h in runs[0]] == [h["train_loss"] for h in runs[1]]
