"""predictor.evaluation.metrics against hand-computed values."""
from __future__ import annotations

import numpy as np
import pytest

from predictor.evaluation.metrics import (
    ade,
    aggregate_per_file,
    best_of_k,
    displacement_errors,
    fde,
    per_file_metrics,
    summary,
)

# two trajectories of 2 steps; errors (3-4-5 triangles): traj 0 -> 5, 10; traj 1 -> 0, 1
TRUTH = np.array([[[3.0, 4.0], [6.0, 8.0]], [[1.0, 1.0], [2.0, 1.0]]])
PRED = np.array([[[0.0, 0.0], [0.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]]])


def test_displacement_ade_fde_by_hand():
    np.testing.assert_allclose(displacement_errors(PRED, TRUTH), [[5.0, 10.0], [0.0, 1.0]])
    assert ade(PRED, TRUTH) == pytest.approx((7.5 + 0.5) / 2)
    assert fde(PRED, TRUTH) == pytest.approx((10.0 + 1.0) / 2)


def test_perfect_prediction_is_zero():
    assert ade(TRUTH, TRUTH) == 0.0 and fde(TRUTH, TRUTH) == 0.0


def test_best_of_k_minimises_ade_and_fde_separately():
    truth = np.zeros((1, 2, 2))
    good_ade = np.array([[[0.0, 0.0], [0.0, 3.0]]])  # errors 0, 3 -> ADE 1.5, FDE 3
    good_fde = np.array([[[4.0, 0.0], [0.0, 1.0]]])  # errors 4, 1 -> ADE 2.5, FDE 1
    min_ade, min_fde = best_of_k(np.stack([good_ade, good_fde]), truth)
    np.testing.assert_allclose(min_ade, [1.5])
    np.testing.assert_allclose(min_fde, [1.0])
    with pytest.raises(ValueError, match=r"\(K, N, T, 2\)"):
        best_of_k(good_ade, truth)


def test_best_of_k_with_one_sample_equals_deterministic():
    min_ade, min_fde = best_of_k(PRED[None], TRUTH)
    assert min_ade.mean() == pytest.approx(ade(PRED, TRUTH))
    assert min_fde.mean() == pytest.approx(fde(PRED, TRUTH))


def test_per_file_and_pooled_fold_figure():
    pred = np.concatenate([PRED, PRED[:1]])
    truth = np.concatenate([TRUTH, TRUTH[:1]])
    files = np.array(["students001", "students003", "students003"])
    per_file = per_file_metrics(pred, truth, files)
    assert per_file["students001"] == {"ade": 7.5, "fde": 10.0, "n_trajectories": 1}
    assert per_file["students003"]["ade"] == pytest.approx((0.5 + 7.5) / 2)
    assert per_file["students003"]["fde"] == pytest.approx((1.0 + 10.0) / 2)
    assert per_file["students003"]["n_trajectories"] == 2
    # the fold's figure pools trajectories (Social GAN): (7.5 + 0.5 + 7.5) / 3, not the mean of file means
    s = summary(pred, truth, files)
    assert s["ade"] == pytest.approx(15.5 / 3) and s["fde"] == pytest.approx(21.0 / 3)
    assert s["n_trajectories"] == 3 and s["per_file"] == per_file
    assert aggregate_per_file([1.0, 3.0], [2.0, 4.0], ["a", "a"]) == {"a": {"ade": 2.0, "fde": 3.0,
                                                                             "n_trajectories": 2}}
    with pytest.raises(ValueError, match="same length"):
        aggregate_per_file([1.0], [1.0], ["a", "b"])


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="does not match"):
        ade(PRED[:, :1], TRUTH)
    with pytest.raises(ValueError, match="does not match"):
        ade(PRED[..., :1], TRUTH[..., :1])


def test_torch_tensors_accepted():
    torch = pytest.importorskip("torch")
    pred = torch.tensor(PRED, requires_grad=True)
    assert ade(pred, torch.tensor(TRUTH)) == pytest.approx(4.0)
    assert fde(pred.float(), TRUTH) == pytest.approx(5.5)


# ---------------------------------------------------------------------------------------------- Col-I
def _trajnet_collision(path1: np.ndarray, path2: np.ndarray, radius: float = 0.1, parts: int = 2) -> bool:
    """TrajNet++'s definition written out plainly: segment by segment, the same fractions of both."""
    for t in range(len(path1) - 1):
        for k in range(parts + 1):
            f = k / parts
            p = path1[t] + (path1[t + 1] - path1[t]) * f
            q = path2[t] + (path2[t + 1] - path2[t]) * f
            if np.hypot(*(p - q)) <= 2 * radius:
                return True
    return False


def test_collisions_match_the_trajnet_definition_on_random_scenes():
    from predictor.evaluation.metrics import collision_rate, collisions

    rng = np.random.default_rng(3)
    sizes = np.array([1, 2, 5, 3, 7, 2])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    paths = np.cumsum(rng.normal(0.0, 0.3, size=(sizes.sum(), 12, 2)), axis=1) + rng.uniform(0, 2, (sizes.sum(), 1, 2))
    expected = np.zeros(sizes.sum(), dtype=bool)
    for w in range(sizes.size):
        members = range(starts[w], starts[w + 1])
        for a in members:
            expected[a] = any(_trajnet_collision(paths[a], paths[b]) for b in members if b != a)
    got = collisions(paths, starts)
    assert expected.any() and not expected.all()  # the scenes are not trivial
    np.testing.assert_array_equal(got, expected)
    assert collision_rate(paths, starts) == pytest.approx(expected.mean())


def test_collision_between_steps_is_found_and_windows_are_separate():
    from predictor.evaluation.metrics import collisions

    t = np.arange(12)[:, None]
    # A and B cross the origin between steps 5 and 6 (their positions at the steps are >= 0.7 m apart)
    a = np.hstack([(t - 5.5) * 1.0, 0 * t])
    b = np.hstack([0 * t, (t - 5.5) * 1.0])
    far = a + [0.0, 10.0]
    paths = np.stack([a, b, far, a.copy()])
    # windows: [A, B, far] and [A-copy alone]: the copy overlaps A everywhere but is in another window
    assert collisions(paths, [0, 3, 4]).tolist() == [True, True, False, False]
    assert collisions(paths, [0, 3, 4], inter_parts=1).tolist() == [False, False, False, False]
    assert collisions(paths, [0, 1, 2, 3, 4]).tolist() == [False] * 4  # all alone
