"""Tests of the RVO2 port in crowdenv.orca: hand-computed cases, LP properties, degenerate scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowdenv.orca import (
    ObstacleSet,
    OrcaParams,
    orca_lines,
    orca_velocities,
    orca_velocities_batched,
    prepare_obstacles,
)

PARAMS = OrcaParams(time_step=0.25, neighbor_dist=10.0, max_neighbors=10, time_horizon=5.0,
                    time_horizon_obst=5.0)


def _violations(lines, i: int, v: np.ndarray) -> np.ndarray:
    """det(direction, point - v) for each line of agent i: > 0 means v violates it."""
    n = lines.counts[i]
    p = lines.points[i, :n]
    d = lines.directions[i, :n]
    return d[:, 0] * (p[:, 1] - v[1]) - d[:, 1] * (p[:, 0] - v[0])


def _random_scene(rng: np.random.Generator, n: int, width: float):
    pos = rng.uniform(-width, width, (n, 2))
    vel = rng.normal(scale=0.8, size=(n, 2))
    pref = rng.normal(scale=1.0, size=(n, 2))
    rad = rng.uniform(0.1, 0.5, n)
    vmax = rng.uniform(0.3, 2.0, n)
    return pos, vel, pref, rad, vmax


def _box(cx: float, cy: float, hx: float, hy: float) -> np.ndarray:
    return np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]])


L_SHAPE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 0.5], [0.5, 0.5], [0.5, 2.0], [0.0, 2.0]])


# ---------------------------------------------------------------------------------------------
# Hand-computed cases
# ---------------------------------------------------------------------------------------------


def test_head_on_symmetric_sidestep_matches_hand_computation() -> None:
    # A at (-2, 0) walking +x, B at (2, 0) walking -x, r = 0.3 each, tau = 5.
    pos = np.array([[-2.0, 0.0], [2.0, 0.0]])
    vel = np.array([[1.0, 0.0], [-1.0, 0.0]])
    out = orca_velocities(pos, vel, vel.copy(), np.full(2, 0.3), np.full(2, 1.0), PARAMS)
    # By hand for A: p = (4, 0), v_rel = (2, 0), R = 0.6, w = v_rel - p / tau = (1.2, 0);
    # w . p > 0 -> project on a leg; det(p, w) = 0 -> right leg,
    # leg = sqrt(16 - 0.36), d = -(4 leg, -4 R) / 16; u = (v_rel . d) d - v_rel;
    # ORCA line through v_A + u / 2 along d; the preferred velocity v_A is projected onto it.
    leg = math.sqrt(16.0 - 0.36)
    d = -np.array([4.0 * leg, -4.0 * 0.6]) / 16.0
    u = (np.dot([2.0, 0.0], d)) * d - np.array([2.0, 0.0])
    point = np.array([1.0, 0.0]) + 0.5 * u
    expected_a = point + np.dot(np.array([1.0, 0.0]) - point, d) * d
    np.testing.assert_allclose(out[0], expected_a, atol=1e-12)
    np.testing.assert_allclose(out[0], [0.9775, -0.14830292], atol=1e-7)
    # Symmetric: B does the mirror image, each takes half of u.
    np.testing.assert_allclose(out[1], -out[0], atol=1e-12)
    lines = orca_lines(pos, vel, vel.copy(), np.full(2, 0.3), np.full(2, 1.0), PARAMS)
    np.testing.assert_allclose(lines.points[0, 0], point, atol=1e-12)
    np.testing.assert_allclose(lines.directions[0, 0], d, atol=1e-12)


def test_collision_case_uses_time_step_cutoff() -> None:
    # Overlapping agents at rest: w = -p / dt; u = (R / dt - |w|) unit(w) pushes them apart.
    pos = np.array([[0.0, 0.0], [0.4, 0.0]])
    zero = np.zeros((2, 2))
    out = orca_velocities(pos, zero, zero, np.full(2, 0.3), np.full(2, 5.0), PARAMS)
    dt, big_r = PARAMS.time_step, 0.6
    u = (big_r / dt - 0.4 / dt)  # along -x for agent 0
    np.testing.assert_allclose(out[0], [-0.5 * u, 0.0], atol=1e-12)
    np.testing.assert_allclose(out[1], [0.5 * u, 0.0], atol=1e-12)


def test_alone_keeps_preferred_velocity_and_clips_to_max_speed() -> None:
    pos = np.array([[0.0, 0.0]])
    out = orca_velocities(pos, np.zeros((1, 2)), np.array([[0.3, -0.4]]), [0.3], [1.0], PARAMS)
    np.testing.assert_allclose(out, [[0.3, -0.4]], atol=1e-15)
    fast = orca_velocities(pos, np.zeros((1, 2)), np.array([[3.0, 4.0]]), [0.3], [1.0], PARAMS)
    np.testing.assert_allclose(fast, [[0.6, 0.8]], atol=1e-15)


def test_far_agents_and_max_neighbors_zero_are_ignored() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0]])
    pref = np.array([[1.0, 0.0], [-1.0, 0.0]])
    alone = orca_velocities(pos, pref, pref, np.full(2, 0.3), np.ones(2), OrcaParams(max_neighbors=0))
    np.testing.assert_allclose(alone, pref)
    short = orca_velocities(pos, pref, pref, np.full(2, 0.3), np.ones(2), OrcaParams(neighbor_dist=0.5))
    np.testing.assert_allclose(short, pref)


def test_max_neighbors_keeps_closest() -> None:
    rng = np.random.default_rng(3)
    pos, vel, pref, rad, vmax = _random_scene(rng, 8, 3.0)
    p1 = OrcaParams(max_neighbors=1)
    out = orca_velocities(pos, vel, pref, rad, vmax, p1)
    for i in range(8):
        d = np.linalg.norm(pos - pos[i], axis=1)
        d[i] = np.inf
        j = int(np.argmin(d))
        pair = orca_velocities(pos[[i, j]], vel[[i, j]], pref[[i, j]], rad[[i, j]], vmax[[i, j]], p1)
        np.testing.assert_allclose(out[i], pair[0], atol=1e-12)


def test_wall_segment_ahead_stops_agent_before_it() -> None:
    # Wall x = 1 from y = -2 to 2; agent at x = -2 walking +x at 1 m/s: within tau_obst = 5 s it
    # may cover at most 3 - 0.3 m, so v_x = 2.7 / 5 = 0.54 (cut-off line of the segment).
    wall = [np.array([[1.0, -2.0], [1.0, 2.0]])]
    v = np.array([[1.0, 0.0]])
    out = orca_velocities(np.array([[-2.0, 0.0]]), v, v, [0.3], [1.0], PARAMS, wall)
    np.testing.assert_allclose(out, [[0.54, 0.0]], atol=1e-12)
    # Same from the other side (a 2-vertex obstacle is two-sided).
    out2 = orca_velocities(np.array([[4.0, 0.0]]), -v, -v, [0.3], [1.0], PARAMS, wall)
    np.testing.assert_allclose(out2, [[-0.54, 0.0]], atol=1e-12)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


@pytest.mark.parametrize("obstacle", ["segment", "box", "oblique"])
def test_obstacle_ahead_path_stays_clear_within_horizon(obstacle: str) -> None:
    if obstacle == "segment":
        poly = np.array([[1.0, -1.0], [1.0, 1.5]])
        pref = np.array([[1.5, 0.1]])
    elif obstacle == "box":
        poly = _box(2.0, 0.2, 0.5, 1.0)
        pref = np.array([[1.5, 0.0]])
    else:
        poly = np.array([[1.0, -2.0], [3.0, 2.0]])  # slanted wall: deflects along it
        pref = np.array([[1.0, 0.0]])
    pos = np.array([[0.0, 0.0]])
    out = orca_velocities(pos, pref, pref, [0.3], [1.5], PARAMS, [poly])
    assert np.linalg.norm(out[0]) <= 1.5 + 1e-9
    edges = [(poly[k], poly[(k + 1) % len(poly)]) for k in range(len(poly))]
    for t in np.linspace(0.0, PARAMS.time_horizon_obst, 101):
        p = pos[0] + t * out[0]
        assert min(_segment_distance(p, a, b) for a, b in edges) >= 0.3 - 1e-9
    if obstacle == "oblique":
        assert out[0, 1] > 0.05  # slides along the wall instead of only braking
    else:
        assert out[0, 0] < pref[0, 0] - 0.1


def test_non_convex_obstacle_lines_are_satisfied() -> None:
    rng = np.random.default_rng(11)
    obstacles = [L_SHAPE + np.array([1.0, 1.0])]
    for _ in range(30):
        pos = rng.uniform(-1.0, 5.0, (1, 2))
        obs = prepare_obstacles(obstacles)
        vel = rng.normal(size=(1, 2))
        pref = rng.normal(size=(1, 2))
        lines = orca_lines(pos, vel, pref, [0.2], [1.5], PARAMS, obs)
        if lines.lp2_feasible[0]:
            assert np.all(_violations(lines, 0, lines.velocities[0]) <= 1e-9)


def test_prepare_obstacles_matches_rvo2_layout() -> None:
    obs = prepare_obstacles([_box(0.0, 0.0, 1.0, 1.0), np.array([[3.0, 0.0], [4.0, 0.0]])])
    assert isinstance(obs, ObstacleSet)
    assert obs.num_edges == 6  # no edge crosses another's line here, so nothing is split
    assert obs.convex.all()
    np.testing.assert_allclose(obs.unit_dirs[4], [1.0, 0.0])
    np.testing.assert_allclose(obs.unit_dirs[5], [-1.0, 0.0])
    np.testing.assert_array_equal(obs.next[4:], [5, 4])
    lshape = prepare_obstacles([L_SHAPE])
    assert lshape.convex[:6].tolist() == [True, True, True, False, True, True]
    assert lshape.convex[6:].all()  # pieces cut off by the k-d tree start at convex split points
    # Two boxes side by side: the k-d tree cuts edges that cross a split line (as RVO2 does).
    split = prepare_obstacles([_box(0.0, 0.0, 1.0, 1.0), _box(0.0, 3.0, 3.0, 0.5), L_SHAPE])
    assert split.num_edges > 4 + 4 + 6
    assert sorted(split.tree_obstacle.tolist()) == list(range(split.num_edges))


# ---------------------------------------------------------------------------------------------
# Properties on random scenes
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(6))
def test_random_scenes_satisfy_lines_and_speed(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for trial in range(25):
        n = int(rng.integers(1, 30))
        pos, vel, pref, rad, vmax = _random_scene(rng, n, float(rng.uniform(1.0, 8.0)))
        obstacles = None
        if trial % 2:
            obstacles = [_box(*rng.uniform(-4, 4, 2), *rng.uniform(0.3, 1.5, 2)),
                         np.array([rng.uniform(-4, 4, 2), rng.uniform(-4, 4, 2)]),
                         L_SHAPE + rng.uniform(-4, 4, 2)]
        params = OrcaParams(max_neighbors=int(rng.integers(0, 12)),
                            time_horizon=float(rng.choice([1.0, 5.0])))
        lines = orca_lines(pos, vel, pref, rad, vmax, params, obstacles)
        out = orca_velocities(pos, vel, pref, rad, vmax, params, obstacles)
        np.testing.assert_array_equal(out, lines.velocities)
        assert np.all(np.isfinite(out))
        assert np.all(np.linalg.norm(out, axis=1) <= vmax + 1e-9)
        for i in range(n):
            if lines.lp2_feasible[i]:
                assert np.all(_violations(lines, i, out[i]) <= 1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_feasible_result_is_closest_point_to_preferred_velocity(seed: int) -> None:
    # LP2's optimum is the projection of v_pref on (disc ∩ half-planes): no sampled feasible
    # point may be closer to v_pref.
    rng = np.random.default_rng(100 + seed)
    pos, vel, pref, rad, vmax = _random_scene(rng, 12, 2.5)
    lines = orca_lines(pos, vel, pref, rad, vmax, PARAMS)
    for i in np.flatnonzero(lines.lp2_feasible):
        ang = rng.uniform(0, 2 * np.pi, 4000)
        rr = vmax[i] * np.sqrt(rng.uniform(0, 1, 4000))
        cand = np.c_[rr * np.cos(ang), rr * np.sin(ang)]
        n = lines.counts[i]
        p, d = lines.points[i, :n], lines.directions[i, :n]
        diff = p[None] - cand[:, None]
        viol = d[None, :, 0] * diff[..., 1] - d[None, :, 1] * diff[..., 0]
        ok = cand[np.all(viol <= 0.0, axis=1)]
        best = np.linalg.norm(lines.velocities[i] - pref[i])
        if len(ok):
            assert np.linalg.norm(ok - pref[i], axis=1).min() >= best - 1e-9


def test_infeasible_packed_scene_uses_lp3_and_stays_finite() -> None:
    rng = np.random.default_rng(5)
    n = 40
    pos = rng.uniform(-0.8, 0.8, (n, 2))  # heavily overlapping crowd
    vel = rng.normal(size=(n, 2))
    pref = rng.normal(size=(n, 2))
    lines = orca_lines(pos, vel, pref, np.full(n, 0.3), np.full(n, 1.0), PARAMS)
    assert not lines.lp2_feasible.all()
    assert np.all(np.isfinite(lines.velocities))
    assert np.all(np.linalg.norm(lines.velocities, axis=1) <= 1.0 + 1e-9)


def test_lp3_minimises_largest_agent_violation() -> None:
    # Agent squeezed from both sides: no velocity satisfies both lines, LP3 balances them.
    pos = np.array([[0.0, 0.0], [0.5, 0.0], [-0.5, 0.0]])
    vel = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    lines = orca_lines(pos, vel, np.zeros((3, 2)), np.full(3, 0.3), np.full(3, 1.0), PARAMS)
    assert not lines.lp2_feasible[0]
    v = lines.velocities[0]
    worst = _violations(lines, 0, v).max()
    rng = np.random.default_rng(0)
    ang = rng.uniform(0, 2 * np.pi, 3000)
    rr = np.sqrt(rng.uniform(0, 1, 3000))
    for c in np.c_[rr * np.cos(ang), rr * np.sin(ang)]:
        assert _violations(lines, 0, c).max() >= worst - 1e-9


@pytest.mark.parametrize("case", ["coincident", "coincident_moving", "zeros", "zero_max_speed",
                                  "zero_radius"])
def test_degenerate_scenes_give_no_nan(case: str) -> None:
    n = 4
    pos = np.zeros((n, 2))
    vel = np.zeros((n, 2))
    pref = np.zeros((n, 2))
    rad = np.full(n, 0.3)
    vmax = np.ones(n)
    if case == "coincident_moving":
        vel[:] = [0.5, 0.2]
        pref[:] = [1.0, 0.0]
    elif case == "zeros":
        pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    elif case == "zero_max_speed":
        vmax[:] = 0.0
        pref[:] = [1.0, 1.0]
    elif case == "zero_radius":
        rad[:] = 0.0
        pos = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    out = orca_velocities(pos, vel, pref, rad, vmax, PARAMS, [np.array([[0.0, 0.0], [1.0, 0.0]])])
    assert np.all(np.isfinite(out))
    assert np.all(np.linalg.norm(out, axis=1) <= vmax + 1e-9)
    if case == "coincident":
        # Coincident pair separates in opposite directions instead of NaN.
        two = orca_velocities(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), rad[:2], vmax[:2], PARAMS)
        np.testing.assert_allclose(two[0], -two[1], atol=1e-12)
        assert np.linalg.norm(two[0]) > 0.1


def test_batched_equals_single_scene_by_scene() -> None:
    rng = np.random.default_rng(7)
    b, n = 6, 9
    scenes = [_random_scene(rng, n, 3.0) for _ in range(b)]
    stacked = [np.stack([s[k] for s in scenes]) for k in range(5)]
    obstacles = [_box(0.0, 0.0, 0.5, 0.5), np.array([[2.0, -3.0], [2.0, 3.0]])]
    out = orca_velocities_batched(*stacked, PARAMS, obstacles)
    assert out.shape == (b, n, 2)
    for k, s in enumerate(scenes):
        np.testing.assert_array_equal(out[k], orca_velocities(*s, PARAMS, obstacles))
    prepared = prepare_obstacles(obstacles)
    np.testing.assert_array_equal(orca_velocities_batched(*stacked, PARAMS, prepared), out)
    np.testing.assert_array_equal(orca_velocities_batched(*stacked, PARAMS, prepared, parallel=True), out)


def test_inactive_agents_have_no_influence() -> None:
    rng = np.random.default_rng(8)
    pos, vel, pref, rad, vmax = _random_scene(rng, 10, 2.0)
    active = np.array([True, False, True, True, False, True, True, True, False, True])
    # Garbage (NaN, negative radius) in padding must not matter.
    pos_pad, rad_pad = pos.copy(), rad.copy()
    pos_pad[~active] = np.nan
    rad_pad[~active] = -1.0
    out = orca_velocities_batched(pos_pad[None], vel[None], pref[None], rad_pad[None], vmax[None], PARAMS,
                                  active=active[None])[0]
    ref = orca_velocities(pos[active], vel[active], pref[active], rad[active], vmax[active], PARAMS)
    np.testing.assert_array_equal(out[active], ref)
    np.testing.assert_array_equal(out[~active], 0.0)


# ---------------------------------------------------------------------------------------------
# Circle crossing
# ---------------------------------------------------------------------------------------------


def test_circle_crossing_20_agents_reach_goals_without_collision_when_feasible() -> None:
    """20 agents (r 0.3) on a 4 m circle swap sides, v_pref 1, dt 0.25, 500 steps.

    Exactly symmetric starts deadlock in RVO2 itself, so positions get a seeded 5 cm jitter. This
    crowd is so dense at the centre that some LPs are infeasible there and RVO2 (checked against
    RVO2 2.0.3: the same 0.513 m minimum on this seed) lets circles overlap a little; ORCA only
    promises no overlap after steps whose linear programs were all feasible, which we check.
    """
    n, radius, r_circle, dt = 20, 0.3, 4.0, 0.25
    ang = 2 * np.pi * np.arange(n) / n
    start = r_circle * np.c_[np.cos(ang), np.sin(ang)]
    goal = -start
    pos = start + np.random.default_rng(0).uniform(-0.05, 0.05, start.shape)
    vel = np.zeros((n, 2))
    rad, vmax = np.full(n, radius), np.ones(n)
    params = OrcaParams(time_step=dt)
    min_dist = np.inf
    off_diag = ~np.eye(n, dtype=bool)
    for _ in range(500):
        to_goal = goal - pos
        dist = np.linalg.norm(to_goal, axis=1)
        pref = to_goal / np.maximum(dist, 1e-12)[:, None] * np.minimum(1.0, dist / dt)[:, None]
        lines = orca_lines(pos, vel, pref, rad, vmax, params)
        vel = lines.velocities
        pos = pos + vel * dt
        gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2)[off_diag]
        if lines.lp2_feasible.all():
            assert gaps.min() >= 2 * radius - 1e-6
        min_dist = min(min_dist, gaps.min())
    assert np.all(np.linalg.norm(goal - pos, axis=1) < 1e-3)
    assert min_dist >= 0.8 * 2 * radius


def test_circle_crossing_sparse_has_no_overlap() -> None:
    # Six agents on a 4 m circle: every LP stays feasible, so there is never any overlap.
    n, radius, dt = 6, 0.3, 0.25
    ang = 2 * np.pi * np.arange(n) / n
    pos = 4.0 * np.c_[np.cos(ang), np.sin(ang)] + np.random.default_rng(1).uniform(-0.05, 0.05, (n, 2))
    goal = -4.0 * np.c_[np.cos(ang), np.sin(ang)]
    vel = np.zeros((n, 2))
    off_diag = ~np.eye(n, dtype=bool)
    for _ in range(300):
        to_goal = goal - pos
        dist = np.linalg.norm(to_goal, axis=1)
        pref = to_goal / np.maximum(dist, 1e-12)[:, None] * np.minimum(1.0, dist / dt)[:, None]
        vel = orca_velocities(pos, vel, pref, np.full(n, radius), np.ones(n), OrcaParams(time_step=dt))
        pos = pos + vel * dt
        assert np.linalg.norm(pos[:, None] - pos[None], axis=2)[off_diag].min() >= 2 * radius - 1e-6
    assert np.all(np.linalg.norm(goal - pos, axis=1) < 1e-3)


# ---------------------------------------------------------------------------------------------
# Bad inputs
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [("time_step", 0.0), ("time_step", -1.0), ("neighbor_dist", 0.0), ("time_horizon", -2.0),
     ("time_horizon_obst", 0.0), ("time_step", float("nan")), ("max_neighbors", -1), ("max_neighbors", 2.5),
     ("max_neighbors", True), ("time_horizon", "5")],
)
def test_params_validation_names_field(field: str, value) -> None:
    with pytest.raises(ValueError, match=field):
        OrcaParams(**{field: value})


def test_params_frozen() -> None:
    with pytest.raises(Exception):
        PARAMS.time_step = 1.0  # type: ignore[misc]


def test_bad_shapes_and_values_raise_clear_errors() -> None:
    pos, vel = np.zeros((3, 2)), np.zeros((3, 2))
    rad, vmax = np.full(3, 0.3), np.ones(3)
    with pytest.raises(ValueError, match="positions"):
        orca_velocities(np.zeros((3, 3)), vel, vel, rad, vmax, PARAMS)
    with pytest.raises(ValueError, match="velocities"):
        orca_velocities(pos, np.zeros((2, 2)), vel, rad, vmax, PARAMS)
    with pytest.raises(ValueError, match="pref_velocities"):
        orca_velocities(pos, vel, np.zeros(3), rad, vmax, PARAMS)
    with pytest.raises(ValueError, match="radii"):
        orca_velocities(pos, vel, vel, np.ones(4), vmax, PARAMS)
    with pytest.raises(ValueError, match="max_speeds"):
        orca_velocities(pos, vel, vel, rad, np.ones((3, 1)), PARAMS)
    with pytest.raises(ValueError, match="radii"):
        orca_velocities(pos, vel, vel, -rad, vmax, PARAMS)
    with pytest.raises(ValueError, match="positions must be finite"):
        orca_velocities(np.full((3, 2), np.nan), vel, vel, rad, vmax, PARAMS)
    with pytest.raises(ValueError, match="params"):
        orca_velocities(pos, vel, vel, rad, vmax, {"time_step": 0.25})
    with pytest.raises(ValueError, match="obstacles\\[0\\]"):
        orca_velocities(pos, vel, vel, rad, vmax, PARAMS, [np.zeros((1, 2))])
    with pytest.raises(ValueError, match="coincident"):
        orca_velocities(pos, vel, vel, rad, vmax, PARAMS, [np.array([[0.0, 0.0], [0.0, 0.0]])])
    with pytest.raises(ValueError, match="list"):
        orca_velocities(pos, vel, vel, rad, vmax, PARAMS, np.array([[0.0, 0.0], [1.0, 0.0]]))
    with pytest.raises(ValueError, match="positions"):
        orca_velocities_batched(pos, vel, vel, rad, vmax, PARAMS)
    bpos, bvel = pos[None], vel[None]
    with pytest.raises(ValueError, match="radii"):
        orca_velocities_batched(bpos, bvel, bvel, rad, vmax[None], PARAMS)
    with pytest.raises(ValueError, match="active"):
        orca_velocities_batched(bpos, bvel, bvel, rad[None], vmax[None], PARAMS, active=np.ones((1, 2), bool))
    with pytest.raises(ValueError, match="active"):
        orca_velocities_batched(bpos, bvel, bvel, rad[None], vmax[None], PARAMS, active=np.ones((1, 3)))
    with pytest.raises(ValueError, match="scene 1"):
        bad = np.zeros((2, 3, 2))
        bad[1, 0, 0] = np.inf
        orca_velocities_batched(bad, np.zeros_like(bad), np.zeros_like(bad), np.full((2, 3), 0.3),
                                np.ones((2, 3)), PARAMS)


def test_empty_scene() -> None:
    z2, z1 = np.zeros((0, 2)), np.zeros(0)
    out = orca_velocities(z2, z2, z2, z1, z1, PARAMS)
    assert out.shape == (0, 2)


# ---------------------------------------------------------------------------------------------
# Optional cross-check against the reference C++ library (skipped unless pyrvo is installed)
# ---------------------------------------------------------------------------------------------


def test_matches_rvo2_reference_when_available() -> None:
    pyrvo = pytest.importorskip("pyrvo")
    rng = np.random.default_rng(42)
    for trial in range(60):
        n = int(rng.integers(1, 20))
        # Round inputs to float32 first, so both sides start from the same numbers.
        pos, vel, pref, rad, vmax = (a.astype(np.float32).astype(np.float64)
                                     for a in _random_scene(rng, n, 4.0))
        box = _box(*rng.uniform(-3, 3, 2), 0.5, 0.8).astype(np.float32).astype(np.float64)
        obstacles = [] if trial % 2 else [box]
        sim = pyrvo.RVOSimulator()
        sim.set_time_step(PARAMS.time_step)
        for i in range(n):
            sim.add_agent(tuple(pos[i]), PARAMS.neighbor_dist, PARAMS.max_neighbors, PARAMS.time_horizon,
                          PARAMS.time_horizon_obst, float(rad[i]), float(vmax[i]), tuple(vel[i]))
            sim.set_agent_pref_velocity(i, tuple(pref[i]))
        for o in obstacles:
            sim.add_obstacle([tuple(v) for v in o])
        sim.process_obstacles()
        sim.do_step()
        ref = np.array([sim.get_agent_velocity(i).to_tuple() for i in range(n)])
        lines = orca_lines(pos, vel, pref, rad, vmax, PARAMS, obstacles)
        feas = lines.lp2_feasible
        # float32 (RVO2) vs float64 (ours); LP3 amplifies rounding, so only LP2 cases are tight.
        np.testing.assert_allclose(lines.velocities[feas], ref[feas], atol=1e-4)
