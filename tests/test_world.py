"""The pymunk world: exact kinematic integration, no collision response, wall queries."""

import copy

import numpy as np
import pytest

from crowdenv.world import World, normalize_walls


def test_kinematic_step_is_exactly_position_plus_velocity_dt():
    rng = np.random.default_rng(0)
    world = World(0.25)
    p = rng.normal(size=(7, 2)) * 3
    world.set_agents(p, np.zeros((7, 2)), np.full(7, 0.3))
    for _ in range(50):
        v = rng.normal(size=(7, 2))
        expected = p + v * 0.25
        got = world.step(v)
        assert np.array_equal(got, expected)  # bit for bit, no drift
        assert np.array_equal(world.velocities, v)
        p = expected


def test_overlapping_agents_are_not_pushed_apart():
    world = World(0.1)
    p = np.array([[0.0, 0.0], [0.1, 0.0], [0.05, 0.05]])  # deep overlap
    world.set_agents(p, np.zeros((3, 2)), np.full(3, 0.3))
    for _ in range(5):
        assert np.array_equal(world.step(np.zeros((3, 2))), p)


def test_step_rejects_wrong_shape():
    world = World(0.25)
    world.set_agents(np.zeros((2, 2)), np.zeros((2, 2)), np.full(2, 0.3))
    with pytest.raises(ValueError, match=r"velocities must have shape \(2, 2\)"):
        world.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="same number of agents"):
        world.set_agents(np.zeros((2, 2)), np.zeros((3, 2)), np.full(2, 0.3))


def test_time_step_must_be_positive():
    with pytest.raises(ValueError, match="time_step"):
        World(-0.25)


def test_normalize_walls_orients_polygons_ccw_and_validates():
    cw = [[0, 0], [0, 1], [1, 1], [1, 0]]
    (v,) = normalize_walls([cw])
    x, y = v[:, 0], v[:, 1]
    assert np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0
    assert normalize_walls(None) == []
    with pytest.raises(ValueError, match=r"walls\[1\] must have shape"):
        normalize_walls([[[0, 0], [1, 0]], [[0, 0]]])
    with pytest.raises(ValueError, match=r"walls\[0\] segment has zero length"):
        normalize_walls([[[1, 1], [1, 1]]])
    with pytest.raises(ValueError, match=r"walls\[0\] has non-finite"):
        normalize_walls([[[0, 0], [np.nan, 1]]])
    with pytest.raises(ValueError, match="zero area"):
        normalize_walls([[[0, 0], [1, 0], [2, 0]]])


def test_swept_wall_hits_segment_and_polygon():
    world = World(0.25, walls=[[[-5, 1], [5, 1]], [[3, -1], [4, -1], [4, 0], [3, 0]]])
    start = np.array([0.0, 0.0])
    ends = np.array([[0.0, 0.5], [0.0, 0.8], [0.0, 3.0], [0.0, 0.0], [3.5, -0.5], [-1, -1]])
    hits = world.swept_wall_hits(start, ends, 0.3)
    # short move clear; touches; tunnels through the wall; standing still; ends inside the box; away
    assert hits.tolist() == [False, True, True, False, True, False]
    # a standing agent inside a polygon is in contact
    assert world.swept_wall_hits(np.array([3.5, -0.5]), np.array([[3.5, -0.5]]), 0.3).tolist() == [True]
    assert not World(0.25).swept_wall_hits(start, ends, 0.3).any()


def test_clear_of_walls_and_concave_polygon():
    # an L-shaped (concave) obstacle: the notch at (1.5, 1.5) is free, the arms are solid
    ell = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]
    world = World(0.25, walls=[ell])
    pts = np.array([[1.6, 1.6], [0.5, 1.5], [1.5, 0.5], [5.0, 5.0]])
    assert world.clear_of_walls(pts, 0.05).tolist() == [True, False, False, True]
    world.set_agents(pts, np.zeros((4, 2)), np.full(4, 0.05))
    assert world.agent_wall_contacts().tolist() == [False, True, True, False]


def test_deepcopy_is_independent():
    world = World(0.25, walls=[[[-5, 1], [5, 1]]])
    world.set_agents(np.zeros((2, 2)), np.zeros((2, 2)), np.full(2, 0.3))
    other = copy.deepcopy(world)
    other.step(np.ones((2, 2)))
    assert np.array_equal(world.positions, np.zeros((2, 2)))
    assert np.array_equal(other.positions, np.full((2, 2), 0.25))
    assert other.swept_wall_hits(np.zeros(2), np.array([[0.0, 0.9]]), 0.3).tolist() == [True]
