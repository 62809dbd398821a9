"""CrowdNav spawns: valid, seeded, bounded."""

import numpy as np
import pytest

from crowdenv.scenarios import (
    Placed,
    SpawnSpec,
    ego_start_goal,
    human_attributes,
    new_goal,
    spawn_humans,
)
from crowdenv.world import World

SPEC = SpawnSpec(circle_radius=4.0, square_width=10.0, discomfort_dist=0.2, max_attempts=1000)


def _ego_placed(radius=0.3):
    start, goal = ego_start_goal(SPEC.circle_radius)
    return Placed(start[None], goal[None], np.array([radius]))


def _spawn(scenario, n, seed=0, spec=SPEC, wall_ok=None, radii=None, v_prefs=None):
    rng = np.random.default_rng(seed)
    radii = np.full(n, 0.3) if radii is None else radii
    v_prefs = np.ones(n) if v_prefs is None else v_prefs
    placed = _ego_placed()
    pos, goals = spawn_humans(scenario, rng, radii, v_prefs, placed, spec, wall_ok)
    return pos, goals, placed, radii


def _assert_separated(points, radii, margin):
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    need = radii[:, None] + radii[None] + margin
    off = ~np.eye(len(points), dtype=bool)
    assert np.all(d[off] >= need[off] - 1e-12)


def test_ego_start_goal_as_crowdnav():
    s, g = ego_start_goal(4.0)
    assert s.tolist() == [0.0, -4.0] and g.tolist() == [0.0, 4.0]


@pytest.mark.parametrize("seed", range(5))
def test_circle_crossing_valid(seed):
    pos, goals, placed, radii = _spawn("circle_crossing", 10, seed)
    assert np.allclose(goals, -pos)
    r = np.linalg.norm(pos, axis=1)
    assert np.all(np.abs(r - 4.0) <= np.sqrt(2) * 0.5 + 1e-9)  # noise +-v_pref/2 per axis
    everyone = placed.radii  # the ego first, then the humans
    _assert_separated(placed.positions, everyone, 0.2)
    _assert_separated(placed.goals, everyone, 0.2)
    cross = np.linalg.norm(placed.positions[:, None] - placed.goals[None], axis=-1)
    need = everyone[:, None] + everyone[None] + 0.2
    off = ~np.eye(len(everyone), dtype=bool)
    assert np.all(cross[off] >= need[off] - 1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_square_crossing_valid(seed):
    pos, goals, placed, radii = _spawn("square_crossing", 10, seed)
    assert np.all(np.abs(pos) <= 5.0) and np.all(np.abs(goals) <= 5.0)
    assert np.all(np.sign(pos[:, 0]) * np.sign(goals[:, 0]) <= 0)  # start and goal on opposite sides
    _assert_separated(placed.positions, placed.radii, 0.2)
    _assert_separated(placed.goals, placed.radii, 0.2)


def test_spawn_is_seeded():
    a = _spawn("circle_crossing", 6, seed=3)[:2]
    b = _spawn("circle_crossing", 6, seed=3)[:2]
    c = _spawn("circle_crossing", 6, seed=4)[:2]
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_random_attributes_ranges():
    rng = np.random.default_rng(0)
    radii, v_prefs = human_attributes(rng, 200, 0.3, 1.0, True, (0.3, 0.5), (0.5, 1.5))
    assert radii.min() >= 0.3 and radii.max() <= 0.5 and radii.std() > 0.02
    assert v_prefs.min() >= 0.5 and v_prefs.max() <= 1.5
    radii, v_prefs = human_attributes(rng, 3, 0.3, 1.0, False, (0.3, 0.5), (0.5, 1.5))
    assert radii.tolist() == [0.3] * 3 and v_prefs.tolist() == [1.0] * 3


def test_impossible_spawn_names_the_value():
    spec = SpawnSpec(circle_radius=1.0, square_width=2.0, discomfort_dist=0.2, max_attempts=50)
    with pytest.raises(ValueError, match=r"human_num=40 is too many for circle_radius=1.0"):
        _spawn("circle_crossing", 40, spec=spec)
    with pytest.raises(ValueError, match=r"human_num=40 is too many for square_width=2.0"):
        _spawn("square_crossing", 40, spec=spec)


def test_unknown_scenario():
    with pytest.raises(ValueError, match="unknown scenario 'spiral'"):
        _spawn("spiral", 2)


def test_spawns_avoid_walls():
    # a solid box over part of the circle (and its mirror image): nobody may start or aim there
    box = [[1.5, 1.5], [6, 1.5], [6, 6], [1.5, 6]]
    world = World(0.25, walls=[box, [[-x, -y] for x, y in box]])
    for seed in range(3):
        pos, goals, _, radii = _spawn("circle_crossing", 8, seed=seed, wall_ok=world.clear_of_walls)
        assert world.clear_of_walls(np.concatenate([pos, goals]), 0.5 - 1e-9).all()


def test_new_goal():
    rng = np.random.default_rng(0)
    assert np.allclose(new_goal("circle_crossing", rng, np.array([1.0, 2.0]), SPEC), [-1.0, -2.0])
    g = new_goal("square_crossing", rng, np.array([3.0, 0.0]), SPEC)
    assert -5.0 <= g[0] <= 0.0 and abs(g[1]) <= 5.0
