"""The crowd environment refuses invalid actions, non-finite velocities and impossible spawns with a
clear error, and a refused call changes nothing (the episode continues as if it never happened)."""

from __future__ import annotations

import numpy as np
import pytest
from _rel import examples
from hypothesis import given
from hypothesis import strategies as st

from crowdenv.env import CrowdEnv

N_ACTIONS = 81

BAD_ACTIONS = st.one_of(
    st.integers(max_value=-1), st.integers(min_value=N_ACTIONS),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=3), st.none(), st.booleans(),
    st.lists(st.integers(0, 80), min_size=2, max_size=3).map(np.array),
    st.sampled_from([np.float32(3.0), np.array([1.5]), np.array([[1, 2]]), np.int64(-4), np.int64(81), 3 + 0j]),
)


def state(env: CrowdEnv):
    return env.time, env.ego_position.copy(), env.human_positions.copy(), env.human_velocities.copy()


def assert_same_state(a, b):
    assert a[0] == b[0]
    for x, y in zip(a[1:], b[1:]):
        np.testing.assert_array_equal(x, y)


@pytest.fixture(scope="module")
def env():
    e = CrowdEnv(human_num=4)
    e.reset(seed=0)
    return e


@examples(60)
@given(action=BAD_ACTIONS)
def test_invalid_action_is_refused_and_changes_nothing(env, action):
    before = state(env)
    with pytest.raises((TypeError, ValueError)) as info:
        env.step(action)
    message = str(info.value)
    assert "action" in message and ("[0, 81)" in message or "single integer" in message), message
    assert_same_state(before, state(env))


@examples(40)
@given(velocity=st.one_of(
    st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True))
    .filter(lambda v: not all(np.isfinite(v))),
    st.lists(st.floats(-1, 1), min_size=0, max_size=4).filter(lambda v: len(v) != 2),
    st.sampled_from(["ab", None, {"x": 1}, [[0.1, 0.2]], ["0.1", "x"]]),
))
def test_non_finite_or_malformed_velocity_is_refused_and_changes_nothing(env, velocity):
    before = state(env)
    with pytest.raises(ValueError, match="velocity must"):
        env.step_velocity(velocity)
    assert_same_state(before, state(env))


@examples(30)
@given(velocity=st.tuples(st.floats(-1e30, 1e30), st.floats(-1e30, 1e30)))
def test_any_finite_velocity_gives_a_finite_step_within_v_pref(velocity):
    env = CrowdEnv(human_num=3)
    env.reset(seed=1)
    obs, reward, *_ = env.step_velocity(velocity)
    assert all(np.isfinite(v).all() for v in obs.values()) and np.isfinite(reward)
    assert np.hypot(*obs["ego"][2:4]) <= env.config.ego_v_pref * (1 + 1e-6)


@examples(20)
@given(actions=st.one_of(st.lists(st.integers(-5, 90), min_size=1, max_size=5).filter(
    lambda a: any(x < 0 or x >= N_ACTIONS for x in a)), st.just([[0, 1]]), st.just([0.5, 1.0])))
def test_invalid_lookahead_actions_are_refused(env, actions):
    before = state(env)
    with pytest.raises((TypeError, ValueError), match="actions"):
        env.lookahead(np.asarray(actions))
    assert_same_state(before, state(env))


def test_the_env_goes_on_after_refused_calls(env):
    env.reset(seed=3)
    for bad in (-1, 81, 2.5, None):
        with pytest.raises((TypeError, ValueError)):
            env.step(bad)
    with pytest.raises(ValueError):
        env.step_velocity([float("nan"), 0.0])
    reference = CrowdEnv(human_num=4)
    reference.reset(seed=3)
    a, b = env.step(5), reference.step(5)
    for key in a[0]:
        np.testing.assert_array_equal(a[0][key], b[0][key])


def test_stepping_a_finished_or_unstarted_episode():
    env = CrowdEnv(human_num=1, time_limit=0.5)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(0)
        done = terminated or truncated
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step(0)


@examples(12)
@given(scenario=st.sampled_from(["circle_crossing", "square_crossing"]), humans=st.integers(25, 40),
       size=st.floats(0.5, 1.5), seed=st.integers(0, 1000))
def test_impossible_spawns_are_refused_with_the_reason(scenario, humans, size, seed):
    env = CrowdEnv(scenario=scenario, human_num=humans, max_humans=humans, circle_radius=size,
                   square_width=2 * size, max_spawn_attempts=50)
    with pytest.raises(ValueError) as info:
        env.reset(seed=seed)
    message = str(info.value)
    assert f"human_num={humans} is too many" in message and scenario in message, message


def test_impossible_config_is_refused_at_construction():
    with pytest.raises(ValueError, match="max_humans=3 is smaller than human_num=5"):
        CrowdEnv(human_num=5, max_humans=3)
    with pytest.raises(ValueError, match="human_radius"):
        CrowdEnv(human_radius=-0.3)
