"""Hand-computed cases for the pair features (the contract between the two stages)."""

import math

import numpy as np
import pytest
import torch

from attention_rl.features import (
    GOAL_DIM,
    PAIR_DIM,
    SELF_DIM,
    Features,
    FeatureSpec,
    finite_difference_velocities,
    frame_features,
    last_headings,
    next_headings,
)

SPEC = FeatureSpec()
N2 = SPEC.cell_count**2


def t(x):
    return torch.tensor(x, dtype=torch.float32)


def map_of(feats: Features, target: int, j: int) -> torch.Tensor:
    """(C, n, n) map of neighbour j as seen by target (channel-major flattening)."""
    return feats.maps[target, j].reshape(len(SPEC.channels), SPEC.cell_count, SPEC.cell_count)


def test_shapes_and_dims():
    P = 5
    f = frame_features(torch.randn(3, P, 2), torch.randn(3, P, 2), None, torch.ones(3, P, dtype=torch.bool),
                       goals=torch.randn(3, P, 2), v_pref=torch.ones(3, P))
    assert f.self_feats.shape == (3, P, SELF_DIM)
    assert f.pair_feats.shape == (3, P, P, PAIR_DIM)
    assert f.maps.shape == (3, P, P, 48)
    assert f.pair_mask.shape == (3, P, P) and f.pair_mask.dtype == torch.bool
    assert f.goal_feats.shape == (3, P, GOAL_DIM)
    assert SPEC.input_dim == 57
    assert not f.pair_mask.diagonal(dim1=-2, dim2=-1).any()


def test_rotation_90_degrees_hand_computed():
    # target 0 at (1, 1) walking +y at 2 m/s; neighbour 1 at (1, 3) walking +x at 1 m/s
    pos, vel = t([[1, 1], [1, 3]]), t([[0, 2], [1, 0]])
    f = frame_features(pos, vel, None, torch.tensor([True, True]), targets=[0])
    assert torch.allclose(f.self_feats[0], t([2.0, 0.3]))
    # ahead by 2 m, moving to the target's right (-y of its frame)
    assert torch.allclose(f.pair_feats[0, 1], t([2.0, 0.0, 0.0, -1.0, 0.3, 2.0 - 0.6, 0.6]), atol=1e-6)
    assert torch.all(f.pair_feats[0, 0] == 0)
    assert f.pair_mask.tolist() == [[False, True]]


def test_radii_used_and_default():
    pos, vel = t([[0, 0], [3, 0]]), t([[1, 0], [0, 0]])
    f = frame_features(pos, vel, t([0.2, 0.5]), torch.tensor([True, True]), targets=[0])
    assert torch.allclose(f.pair_feats[0, 1, 4:], t([0.5, 3 - 0.7, 0.7]))
    spec = FeatureSpec(default_radius=0.4)
    f = frame_features(pos, vel, None, torch.tensor([True, True]), targets=[0], spec=spec)
    assert torch.allclose(f.pair_feats[0, 1, 4:], t([0.4, 3 - 0.8, 0.8]))


def test_standing_still_uses_heading_else_world_axis():
    pos, vel = t([[1, 1], [1, 3]]), t([[0, 0], [1, 0]])
    pres = torch.tensor([True, True])
    f = frame_features(pos, vel, None, pres, headings=t([math.pi / 2, 0.0]), targets=[0])
    assert torch.allclose(f.pair_feats[0, 1, :4], t([2.0, 0.0, 0.0, -1.0]), atol=1e-6)
    assert f.self_feats[0, 0] == 0
    f = frame_features(pos, vel, None, pres, targets=[0])  # no heading: world frame
    assert torch.allclose(f.pair_feats[0, 1, :4], t([0.0, 2.0, 1.0, 0.0]), atol=1e-6)
    # below speed_eps counts as standing
    f = frame_features(pos, t([[1e-4, 0], [1, 0]]), None, pres, headings=t([math.pi / 2, 0.0]), targets=[0])
    assert torch.allclose(f.pair_feats[0, 1, :4], t([2.0, 0.0, 0.0, -1.0]), atol=1e-5)


def test_map_cells_at_borders_world_frame():
    # j = 0 at the origin walking +x: its frame is the world frame
    others = [
        ([0.0, 0.5], [1.0, 2.0]),    # on the inner border x = 0 -> higher cell ix=2, iy=2
        ([0.2, 0.9], [3.0, 0.0]),    # same cell (2, 2) -> count 2, means (2, 1)
        ([-2.0, -2.0], [0.5, 0.5]),  # lower outer border is inside: cell (0, 0)
        ([2.0, 0.0], [9.0, 9.0]),    # upper outer border is outside: ignored
        ([1.0, -1.0], [0.0, -1.0]),  # both inner borders -> higher cells ix=3, iy=1
        ([-0.5, 1.999], [0.0, 0.0]),  # cell ix=1, iy=3, zero velocity still counts
        ([5.0, 5.0], [1.0, 1.0]),    # far away: ignored
    ]
    pos = t([[0.0, 0.0]] + [p for p, _ in others])
    vel = t([[1.0, 0.0]] + [v for _, v in others])
    f = frame_features(pos, vel, None, torch.ones(len(pos), dtype=torch.bool))
    m = map_of(f, target=1, j=0)  # map of j as seen by target 1 (target 1 is one of its k)
    occ, mvx, mvy = m
    expected_occ = torch.zeros(4, 4)
    expected_occ[2, 2] = 2
    expected_occ[0, 0] = 1
    expected_occ[1, 3] = 1
    expected_occ[3, 1] = 1
    assert torch.equal(occ, expected_occ)  # indexed [iy, ix]
    assert torch.allclose(mvx[2, 2], t(2.0)) and torch.allclose(mvy[2, 2], t(1.0))
    assert torch.allclose(mvx[0, 0], t(0.5)) and torch.allclose(mvy[0, 0], t(0.5))
    assert mvx[1, 3] == 0 and mvy[1, 3] == -1
    assert mvx[3, 1] == 0 and mvy[3, 1] == 0
    # empty cells have zero mean velocity
    assert torch.all(mvx[expected_occ == 0] == 0) and torch.all(mvy[expected_occ == 0] == 0)
    # the map of j does not depend on who looks at it
    assert torch.equal(f.maps[2, 0], f.maps[1, 0])
    # channel-major flattening: occupancy block first, flat index iy * n + ix
    assert f.maps[1, 0, 2 * 4 + 2] == 2 and f.maps[1, 0, N2 + 2 * 4 + 2] == 2.0


def test_map_in_neighbours_own_rotated_frame():
    # j = 0 walks +y: its local x is world +y, local y is world -x
    pos = t([[0.0, 0.0], [0.0, 1.0], [-1.5, 0.0], [5.0, 5.0]])
    vel = t([[0.0, 1.0], [1.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    f = frame_features(pos, vel, None, torch.ones(4, dtype=torch.bool))
    occ, mvx, mvy = map_of(f, target=3, j=0)
    # k=1: world (0, 1) -> local (1, 0) -> ix=3, iy=2; velocity (1, 0) -> local (0, -1)
    assert occ[2, 3] == 1 and torch.allclose(mvx[2, 3], t(0.0), atol=1e-6) and mvy[2, 3] == -1
    # k=2: world (-1.5, 0) -> local (0, 1.5) -> ix=2, iy=3; velocity (0, 2) -> local (2, 0)
    assert occ[3, 2] == 1 and mvx[3, 2] == 2 and torch.allclose(mvy[3, 2], t(0.0), atol=1e-6)
    assert occ.sum() == 2


def test_pedestrian_alone_has_no_pairs_and_no_nan():
    pos = t([[0, 0], [1, 1], [2, 2]])
    pres = torch.tensor([True, False, False])
    f = frame_features(pos, torch.zeros(3, 2), None, pres, goals=t([[3, 0]] * 3), v_pref=t([1, 1, 1]))
    assert not f.pair_mask.any()
    for x in (f.self_feats, f.pair_feats, f.maps, f.goal_feats):
        assert torch.isfinite(x).all()
    assert torch.all(f.pair_feats == 0) and torch.all(f.maps == 0)
    f1 = frame_features(t([[0, 0]]), t([[0, 0]]), None, torch.tensor([True]))
    assert f1.pair_mask.shape == (1, 1) and not f1.pair_mask.any()


def test_absent_pedestrians_contribute_nothing():
    rng = np.random.default_rng(0)
    pos = rng.uniform(-2, 2, (4, 2)).astype(np.float32)
    vel = rng.uniform(-1, 1, (4, 2)).astype(np.float32)
    base = frame_features(pos, vel, None, np.ones(4, bool))
    # an absent pedestrian with garbage (NaN) state, placed in the middle
    pos5 = np.insert(pos, 2, [np.nan, np.nan], axis=0)
    vel5 = np.insert(vel, 2, [np.nan, 1e9], axis=0)
    pres5 = np.array([True, True, False, True, True])
    f = frame_features(pos5, vel5, np.array([0.3, 0.3, np.nan, 0.3, 0.3]), pres5)
    keep = [0, 1, 3, 4]
    assert torch.allclose(f.pair_feats[keep][:, keep], base.pair_feats)
    assert torch.allclose(f.maps[keep][:, keep], base.maps)
    assert torch.equal(f.pair_mask[keep][:, keep], base.pair_mask)
    assert not f.pair_mask[2].any() and not f.pair_mask[:, 2].any()
    assert torch.all(f.pair_feats[:, 2] == 0) and torch.all(f.self_feats[2] == 0)
    assert all(torch.isfinite(x).all() for x in (f.pair_feats, f.maps, f.self_feats))


def rotate_np(x, a):
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return x @ R.T


def test_invariance_to_global_rotation_and_translation():
    rng = np.random.default_rng(1)
    P = 7
    pos = rng.uniform(-3, 3, (P, 2))
    vel = rng.uniform(-1, 1, (P, 2))
    vel[3] = 0.0  # one standing still: its heading must rotate with the scene
    head = rng.uniform(-math.pi, math.pi, P)
    goals = rng.uniform(-4, 4, (P, 2))
    pres = np.ones(P, bool)
    pres[5] = False
    a, shift = 0.7, np.array([10.0, -4.0])
    f0 = frame_features(pos, vel, None, pres, headings=head, goals=goals, v_pref=np.ones(P))
    f1 = frame_features(rotate_np(pos, a) + shift, rotate_np(vel, a), None, pres, headings=head + a,
                        goals=rotate_np(goals, a) + shift, v_pref=np.ones(P))
    for name in ("self_feats", "pair_feats", "maps", "goal_feats"):
        assert torch.allclose(getattr(f0, name), getattr(f1, name), atol=1e-4), name
    assert torch.equal(f0.pair_mask, f1.pair_mask)


def test_batched_equals_per_frame_and_numpy_input():
    rng = np.random.default_rng(2)
    T, P = 4, 6
    pos = rng.uniform(-3, 3, (T, P, 2)).astype(np.float32)
    vel = rng.uniform(-1, 1, (T, P, 2)).astype(np.float32)
    pres = rng.uniform(size=(T, P)) > 0.3
    fb = frame_features(pos, vel, None, pres, targets=[0, 2])
    for k in range(T):
        fk = frame_features(torch.from_numpy(pos[k]), torch.from_numpy(vel[k]), None,
                            torch.from_numpy(pres[k]), targets=torch.tensor([0, 2]))
        assert torch.allclose(fb.pair_feats[k], fk.pair_feats) and torch.allclose(fb.maps[k], fk.maps)
        assert torch.equal(fb.pair_mask[k], fk.pair_mask)


def test_goal_features_in_goal_frame():
    # target at (1, 1) walking (0.6, 0.8); goal (1, 4) is 3 m straight up: along = 0.8, across = -0.6
    # (the velocity points to the right of the goal direction; across = goal_x * v_y - goal_y * v_x).
    pos, vel = t([[1, 1], [4, 4]]), t([[0.6, 0.8], [0, 0]])
    f = frame_features(pos, vel, None, torch.tensor([True, True]), goals=t([[1, 4], [0, 0]]),
                       v_pref=t([1.2, 1.0]), targets=[0])
    assert torch.allclose(f.goal_feats[0], t([3.0, 0.8, -0.6, 1.2]), atol=1e-6)
    # standing on the goal: no direction, no NaN
    g = frame_features(pos, vel, None, torch.tensor([True, True]), goals=t([[1, 1], [0, 0]]),
                       v_pref=t([1.2, 1.0]), targets=[0])
    assert torch.isfinite(g.goal_feats).all() and float(g.goal_feats[0, 0]) == 0.0
    with pytest.raises(ValueError, match="v_pref"):
        frame_features(pos, vel, None, torch.tensor([True, True]), goals=t([[1, 4], [0, 0]]))


def test_bad_inputs_named():
    with pytest.raises(ValueError, match="velocities shape"):
        frame_features(torch.zeros(3, 2), torch.zeros(2, 2), None, torch.ones(3, dtype=torch.bool))
    with pytest.raises(ValueError, match="targets"):
        frame_features(torch.zeros(3, 2), torch.zeros(3, 2), None, torch.ones(3, dtype=torch.bool),
                       targets=[3])
    with pytest.raises(ValueError, match="radii"):
        frame_features(torch.zeros(3, 2), torch.zeros(3, 2), torch.ones(4), torch.ones(3, dtype=torch.bool))
    with pytest.raises(ValueError, match="cell_size"):
        FeatureSpec(cell_size=0)
    with pytest.raises(ValueError, match="channels"):
        FeatureSpec(channels=("occupancy", "speed"))


def test_spec_dict_round_trip():
    spec = FeatureSpec(cell_count=3, channels=("occupancy",))
    assert FeatureSpec.from_dict(spec.to_dict()) == spec
    assert spec.map_dim == 9
    with pytest.raises(ValueError, match="unknown"):
        FeatureSpec.from_dict({**spec.to_dict(), "extra": 1})


def test_finite_difference_velocities_past_only():
    pos = t([[[0, 0], [5, 5]], [[1, 0], [9, 9]], [[1, 2], [6, 5]], [[2, 2], [6, 6]]])  # (T=4, P=2, 2)
    pres = torch.tensor([[True, True], [True, False], [True, True], [True, True]])
    v = finite_difference_velocities(pos, pres, dt=0.5)
    assert torch.equal(v[0], torch.zeros(2, 2))
    assert torch.allclose(v[1, 0], t([2, 0])) and torch.equal(v[1, 1], t([0, 0]))
    assert torch.allclose(v[2, 0], t([0, 4])) and torch.equal(v[2, 1], t([0, 0]))  # previous frame absent
    assert torch.allclose(v[3, 0], t([2, 0])) and torch.allclose(v[3, 1], t([0, 2]))
    # changing the future does not change the past
    pos2 = pos.clone()
    pos2[3] += 100
    assert torch.equal(finite_difference_velocities(pos2, pres, 0.5)[:3], v[:3])


def test_last_headings_forward_filled():
    vel = t([[[0, 0]], [[0, 1]], [[0, 0]], [[-1, 0]], [[0, 0]]])  # (T=5, P=1, 2)
    pres = torch.tensor([[True], [True], [True], [False], [True]])
    h = last_headings(vel, pres, speed_eps=1e-3)
    assert torch.allclose(h[:, 0], t([0, math.pi / 2, math.pi / 2, math.pi / 2, math.pi / 2]))
    h = last_headings(vel, torch.ones(5, 1, dtype=torch.bool), initial=t([1.0]))
    assert torch.allclose(h[:, 0], t([1.0, math.pi / 2, math.pi / 2, math.pi, math.pi]))


def test_next_headings_is_one_more_frame_of_last_headings():
    """Adding frames one at a time with next_headings gives last_headings over all of them (every pedestrian
    present), bit for bit: the rollout's per-step heading is the scorer's forward-fill rule."""
    g = torch.Generator().manual_seed(3)
    vel = torch.randn(9, 6, 2, generator=g) * 0.3
    vel[2:5, :3] = 0.0  # standing still for a while: the heading is carried
    vel[6, 1] = 1e-4  # slower than speed_eps: carried too
    start = torch.rand(6, generator=g) * 6.0 - 3.0
    full = last_headings(vel, torch.ones(9, 6, dtype=torch.bool), 1e-3, initial=start)
    h = start
    for k in range(9):
        h = next_headings(vel[k], h, 1e-3)
        assert torch.equal(h, full[k]), k


def test_features_helpers():
    f = frame_features(torch.randn(4, 3, 2), torch.randn(4, 3, 2), None, torch.ones(4, 3, dtype=torch.bool),
                       goals=torch.randn(4, 3, 2), v_pref=torch.ones(4, 3))
    g = Features.cat([f[:2], f[2:]])
    assert torch.equal(g.maps, f.maps) and torch.equal(g.goal_feats, f.goal_feats)
    h = Features.from_dict(f.to_dict())
    assert torch.equal(h.pair_feats, f.pair_feats)
    assert f.batch_shape == (4,)
