"""TrajNet++ categories (predictor.evaluation.categories) and the per_type figures built on them.

Each scene below is made so that exactly one of get_type's rules can hold, from its definition: a walker who
barely moves is static; a straight walker at constant speed is linear (a Kalman filter extrapolates it
exactly); a walker who turns sharply after the observed frames is neither, and is interacting exactly when
somebody stands a few metres ahead of it in the future frames (within 15 deg of its heading, nearer than 5 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from predictor.data.eth_ucy import WindowSet
from predictor.evaluation import metrics
from predictor.evaluation.categories import SUBTYPES, TYPES, CategoryRules, categorise, categorise_windows
from predictor.evaluation.record import evaluation_record

T, OBS = 20, 8


def _straight(start: tuple[float, float], velocity: tuple[float, float]) -> np.ndarray:
    t = np.arange(T)[:, None] * 0.4
    return np.asarray(start) + t * np.asarray(velocity)


def _turning(start: tuple[float, float]) -> np.ndarray:
    """1.2 m/s along +x for the observed frames, then a sharp turn to +y: ends metres off any straight line."""
    path = _straight(start, (1.2, 0.0))
    after = np.arange(1, T - OBS + 1)[:, None] * 0.4 * np.array([0.0, 1.2])
    path[OBS:] = path[OBS - 1] + after
    return path


def _windows(scenes: list[list[np.ndarray]]) -> WindowSet:
    positions = np.stack([p for scene in scenes for p in scene]).astype(np.float32)
    sizes = [len(scene) for scene in scenes]
    start = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
    return WindowSet(positions=positions, window_index=np.repeat(np.arange(len(scenes)), sizes),
                     window_start=start, file_stem=np.array(["scene"] * len(scenes)),
                     frame_ids=np.arange(len(scenes), dtype=np.int64) * 10,
                     ped_ids=np.arange(positions.shape[0], dtype=np.int64))


def _scenes() -> tuple[list[list[np.ndarray]], list[str]]:
    standing = _straight((0.0, 0.0), (0.02, 0.01))  # 0.4 m over the window
    linear = _straight((0.0, 0.0), (1.0, 0.5))
    turner_alone = _turning((0.0, 0.0))
    turner = _turning((0.0, 0.0))
    # stands 2 m ahead of where the turner heads in the future (+y from its turning point): interacting
    bystander = np.repeat(turner[OBS - 1][None] + np.array([0.0, 2.5]), T, axis=0)
    # the turner_alone scene's companion is far behind it: nobody ahead within 5 m
    far = np.repeat(np.array([[-30.0, -30.0]]), T, axis=0)
    scenes = [[standing, far.copy()], [linear, far.copy() + 1.0], [turner_alone, far.copy() + 2.0],
              [turner, bystander]]
    expected = ["static", "static", "linear", "static", "non_interacting", "static", "interacting", "static"]
    return scenes, expected


def test_each_rule_holds_where_the_scene_is_made_for_it() -> None:
    scenes, expected = _scenes()
    ws = _windows(scenes)
    type_index, subtypes = categorise_windows(ws.positions, ws.window_start, OBS, CategoryRules())
    assert [TYPES[i] for i in type_index] == expected
    assert not subtypes[type_index != TYPES.index("interacting")].any()  # sub-types only for interacting ones
    assert subtypes[type_index == TYPES.index("interacting")].any(axis=1).all()  # get_interaction_type: >= 1


def test_group_walkers_side_by_side_are_a_group() -> None:
    a = _turning((0.0, 0.0))
    b = a + np.array([0.0, 0.5])  # 0.5 m to its left all along: mean < 0.8 m, std 0 < 0.2 m
    type_index, subtypes = categorise_windows(np.stack([a, b]), np.array([0, 2]), OBS, CategoryRules())
    assert [TYPES[i] for i in type_index] == ["interacting", "interacting"]
    assert subtypes[:, SUBTYPES.index("group")].all()


def test_thresholds_move_the_boundaries() -> None:
    scenes, _ = _scenes()
    ws = _windows(scenes)
    strict = categorise_windows(ws.positions, ws.window_start, OBS, CategoryRules(static_threshold=0.1))[0]
    assert TYPES[strict[0]] != "static"  # 0.4 m moved: static only under the default 1 m
    with pytest.raises(ValueError, match="eval.categories.linear_threshold"):
        CategoryRules(linear_threshold=0.0)


def test_categories_are_cached_per_file_and_reproducible(tmp_path) -> None:
    scenes, expected = _scenes()
    ws = _windows(scenes)
    first, report = categorise(ws, cache_dir=tmp_path, workers=1)
    assert report == {"scene": "computed"} and len(list(tmp_path.glob("scene-*.npz"))) == 1
    again, report = categorise(ws, cache_dir=tmp_path, workers=1)
    assert report == {"scene": "hit"}
    np.testing.assert_array_equal(first.type_index, again.type_index)
    np.testing.assert_array_equal(first.subtypes, again.subtypes)
    moved = _windows(scenes)
    moved.positions = moved.positions + np.float32(0.25)  # other windows: another key, computed anew
    assert categorise(moved, cache_dir=tmp_path, workers=1)[1] == {"scene": "computed"}
    assert [TYPES[i] for i in first.type_index] == expected


def test_collisions_against_others_is_col_ii() -> None:
    rng = np.random.default_rng(0)
    truth = rng.normal(0.0, 1.0, (6, 12, 2))
    start = np.array([0, 3, 6])
    # a prediction equal to the truth collides with the neighbours' truths exactly when the truths collide
    np.testing.assert_array_equal(metrics.collisions(truth, start, others=truth), metrics.collisions(truth, start))
    pred = truth.copy()
    pred[0] = truth[1]  # pedestrian 0 predicted onto pedestrian 1's real path: a Col-II hit for 0 ...
    hits = metrics.collisions(pred, start, others=truth)
    assert hits[0]
    far = truth + np.array([100.0, 0.0]) * np.arange(6)[:, None, None]  # ... and none once everyone is apart
    assert not metrics.collisions(far, start, others=far).any()


def test_per_type_figures_are_the_masked_figures_and_cover_everyone() -> None:
    scenes, _ = _scenes()
    ws = _windows(scenes)
    categories = categorise(ws, workers=1)[0]
    record = evaluation_record(None, ws, categories=categories, n_samples=0)
    per_type = record["per_type"]
    assert set(per_type) == {*TYPES, *(f"interacting:{s}" for s in SUBTYPES)}
    assert sum(per_type[t]["baselines"]["constant_velocity"]["n"] for t in TYPES) == ws.n_trajectories
    cv = ws.observed()[:, -1:] + (ws.observed()[:, -1:] - ws.observed()[:, -2:-1]) * np.arange(1, 13)[None, :, None]
    errors = np.linalg.norm(cv - ws.future(), axis=-1)
    mask = categories.masks()["static"]
    assert per_type["static"]["baselines"]["constant_velocity"]["ade"] == pytest.approx(errors[mask].mean(), rel=1e-5)
    assert per_type["linear"]["baselines"]["constant_velocity"]["fde"] == pytest.approx(
        errors[categories.masks()["linear"], -1].mean(), abs=1e-5)
    assert per_type["interacting:leader_follower"]["baselines"]["linear"]["n"] <= per_type["interacting"][
        "baselines"]["linear"]["n"]


@pytest.mark.parametrize("fold,eth_version", [(f, "sgan") for f in ("eth", "hotel", "univ", "zara1", "zara2", "all")]
                         + [("eth", "original"), ("all", "original")])
def test_the_shipped_categories_cover_every_test_split(fold: str, eth_version: str) -> None:
    """A change of the rules, the package version or the windows needs the shipped entries made again."""
    from predictor.data.eth_ucy import DataConfig, load_split
    from predictor.evaluation.categories import shipped

    status = shipped(load_split(DataConfig(fold=fold, eth_version=eth_version), "test"))
    assert status and all(status.values()), status
