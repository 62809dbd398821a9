"""The replay scenario (crowdenv/Replay-v0): recorded pedestrians as the crowd.

Reference positions are read here from the raw ETH/UCY text file with numpy and interpolated independently;
the rest are properties: the look-ahead equals stepping, replayed humans ignore the ego while reacting ones
do not, the fold rule, seeding, the checkers, rendering.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import crowdenv  # noqa: F401 - registers the ids
from crowdenv.env import CrowdEnv, EnvConfig
from crowdenv.recordings import ReplayConfig
from crowdenv.replay import ReplayEnv, make_env
from tests.test_env import _assert_lookahead_matches_steps

RAW = Path(__file__).resolve().parents[1] / "predictor" / "datasets" / "eth_ucy" / "all_data"


def replay_env(**replay) -> ReplayEnv:
    return ReplayEnv(max_humans=30, replay={"rotate": False, **replay})


def recorded_positions(name: str, time: float, ped_count_hint: int = 0) -> np.ndarray:
    """Every pedestrian at ``time`` s from the recording's first frame, straight from the text file:
    linear between its two recorded frames around ``time`` when both exist 0.4 s apart."""
    raw = np.loadtxt(RAW / f"{name}.txt")
    frames = np.unique(raw[:, 0])
    step = np.min(np.diff(frames))
    t = (raw[:, 0] - frames[0]) / step * 0.4
    out = []
    for ped in np.unique(raw[:, 1]):
        rows = raw[raw[:, 1] == ped]
        tt = t[raw[:, 1] == ped]
        before, after = tt <= time + 1e-9, tt >= time - 1e-9
        if not before.any() or not after.any():
            continue
        i, j = np.flatnonzero(before)[-1], np.flatnonzero(after)[0]
        if tt[j] - tt[i] > 0.4 + 1e-6:
            continue  # a gap in the track: absent
        w = 0.0 if j == i else (time - tt[i]) / (tt[j] - tt[i])
        out.append((1 - w) * rows[i, 2:4] + w * rows[j, 2:4])
    return np.array(out).reshape(-1, 2)


def _present_in_recording_frame(env: ReplayEnv, obs, info) -> np.ndarray:
    k = int(obs["mask"].sum())
    p = obs["humans"][:k, :2].astype(float)
    c, s = math.cos(-info["scene_angle"]), math.sin(-info["scene_angle"])
    back = np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], axis=1)
    return back + np.array(info["scene_origin"])


def _same_sets(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    if a.shape != b.shape:
        return False
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return bool((d.min(axis=1) < atol).all() and (d.min(axis=0) < atol).all())


def test_replayed_humans_are_where_the_recording_has_them():
    env = ReplayEnv(max_humans=40, replay={"rotate": True})
    obs, info = env.reset(seed=3, options={"recording": "crowds_zara03", "start": 78.1})
    assert info["recording"] == "crowds_zara03" and info["clip_start"] == pytest.approx(78.1)
    rng = np.random.default_rng(0)
    for k in range(12):
        got = _present_in_recording_frame(env, obs, info)
        want = recorded_positions("crowds_zara03", 78.1 + 0.25 * k)
        assert len(want) > 3 and _same_sets(got, want, atol=1e-4), k
        obs, _, term, trunc, info = env.step(int(rng.integers(81)))
        if term or trunc:
            break


def test_replay_ignores_the_ego_and_react_avoids_it():
    def humans_after(mode: str, action: int) -> np.ndarray:
        env = replay_env(mode=mode)
        env.reset(seed=0, options={"recording": "crowds_zara03", "start": 78.0})  # 18 people
        for _ in range(12):
            obs, *_ = env.step(action)
        return env.world.positions[1:].copy()

    # the robot standing at its start against walking north (heading 4 of 16) at full speed through the crowd
    north = 1 + 4 * 5 + 4
    assert np.array_equal(humans_after("replay", 0), humans_after("replay", north))
    assert not np.allclose(humans_after("react", 0), humans_after("react", north))


def test_react_humans_walk_from_recorded_start_towards_recorded_goal():
    env = replay_env(mode="react")
    obs, info = env.reset(seed=0, options={"recording": "crowds_zara03", "start": 200.0})
    goals, start = env._h_goal.copy(), env.world.positions[1:].copy()
    here = env._present.copy()
    for _ in range(8):
        env.step(0)
    moved = env._present & here
    assert moved.any()
    before = np.linalg.norm(start[moved] - goals[moved], axis=1)
    after = np.linalg.norm(env.world.positions[1:][moved] - goals[moved], axis=1)
    walking = env._h_vpref[moved] > 0.3
    assert (after[walking] < before[walking]).all()  # every walker got nearer its goal
    speed = np.linalg.norm(env.world.velocities[1:][moved], axis=1)
    assert (speed <= env._h_vpref[moved] + 1e-6).all()  # never faster than it walked in the recording


def test_react_distance_switches_only_near_the_ego():
    env = replay_env(mode="react", react_distance=1.5)
    env.reset(seed=1, options={"recording": "uni_examples", "start": 30.0})
    for _ in range(20):
        gap = np.linalg.norm(env.world.positions[1:] - env.world.positions[0], axis=1)
        near = env._present & (gap < 1.5)
        env.step(3)
        assert (env._reacting[near & env._present] | ~env._present[near & env._present]).all()
    far_never = ~env._gone & ~env._reacting
    assert far_never.any()  # people the ego never came near still replay


@pytest.mark.parametrize("replay", [{"mode": "replay"}, {"mode": "react"}, {"mode": "react", "react_distance": 2.0},
                                    {"mode": "replay", "ego": "pedestrian"}])
def test_lookahead_equals_stepping(replay):
    env = ReplayEnv(max_humans=6, replay=replay)
    rng = np.random.default_rng(2)
    for seed in range(20):  # a few random steps into an episode that goes on (random actions may collide)
        env.reset(seed=seed)
        if not any(any(env.step(int(rng.integers(81)))[2:4]) for _ in range(5)):
            break
    assert env.time == pytest.approx(1.25)
    _assert_lookahead_matches_steps(env)


def test_pedestrian_ego_takes_over_a_recorded_walk():
    env = replay_env(ego="pedestrian", min_ego_travel=3.0, min_ego_time=5.0)
    obs, info = env.reset(seed=2, options={"recording": "crowds_zara03", "start": 78.0})
    start, goal = obs["ego"][:2].astype(float), obs["ego"][5:7].astype(float)
    assert np.linalg.norm(goal - start) >= 3.0
    back = lambda p: np.asarray(p) + np.array(info["scene_origin"])  # noqa: E731 - rotate=False
    everyone = recorded_positions("crowds_zara03", 78.0)
    d = np.linalg.norm(everyone - back(start), axis=1)
    assert d.min() < 1e-4  # the ego stands where a recorded pedestrian stood
    humans = _present_in_recording_frame(env, obs, info)
    assert len(humans) == len(everyone) - 1 and not (np.linalg.norm(humans - back(start), axis=1) < 1e-4).any()


def test_people_enter_and_leave_and_the_observation_keeps_the_nearest():
    env = ReplayEnv(max_humans=3, replay={"rotate": False})
    obs, info = env.reset(seed=0, options={"recording": "crowds_zara03", "start": 78.0})
    assert info["humans_present"] > 3 and info["humans_dropped"] == info["humans_present"] - 3
    everyone = env.world.positions[1:][env._present]
    gaps = np.sort(np.linalg.norm(everyone - obs["ego"][:2], axis=1))
    kept = np.linalg.norm(obs["humans"][:3, :2] - obs["ego"][:2], axis=1)
    assert np.allclose(np.sort(kept), gaps[:3], atol=1e-5)  # the three nearest
    counts, dropped = [], []
    for _ in range(60):
        obs, _, term, trunc, info = env.step(0)
        counts.append(info["humans_present"])
        dropped.append(info["humans_dropped"])
        k = int(obs["mask"].sum())
        assert k == min(3, info["humans_present"]) and info["humans_dropped"] == info["humans_present"] - k
        assert not obs["mask"][k:].any() and not obs["humans"][k:].any()
        if term or trunc:
            break
    assert len(set(counts)) > 1 and max(dropped) > 0


def test_seeding_and_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    def episode(seed):
        env = gymnasium.make("crowdenv/Replay-v0", max_humans=20)
        obs, info = env.reset(seed=seed)
        out = [obs["humans"].copy()]
        for a in (3, 7, 0, 40):
            out.append(env.step(a)[0]["humans"].copy())
        return info["recording"], info["clip_start"], out

    a, b, c = episode(5), episode(5), episode(6)
    assert a[:2] == b[:2] and all(np.array_equal(x, y) for x, y in zip(a[2], b[2]))
    assert a[:2] != c[:2]
    check_env(ReplayEnv(max_humans=20, render_mode="rgb_array", render_size=64).unwrapped, skip_render_check=False)
    sb3_check_env(ReplayEnv(max_humans=20), warn=True)
    env = ReplayEnv(max_humans=3, render_mode="rgb_array", render_size=64)
    obs, _ = env.reset(seed=0, options={"recording": "crowds_zara03", "start": 78.0})
    with pytest.raises(ValueError, match="humans of the last observation"):
        env.set_attention(np.full(int(env._present.sum()), 0.5))
    env.set_attention(np.full(int(obs["mask"].sum()), 0.5))
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.std() > 0


def test_the_fold_rule_and_bad_settings_name_the_key():
    for bad, words in (({"recordings": ["biwi_eth"]}, "must name its fold"),
                       ({"recordings": ["biwi_eth"], "fold": "eth"}, "test scene of replay.fold=eth"),
                       ({"recordings": ["zara9"]}, "unknown"), ({"mode": "walk"}, "replay.mode"),
                       ({"ego": "dog"}, "replay.ego"), ({"react_distance": 0}, "react_distance"),
                       ({"fold": "moon"}, "replay.fold"), ({"min_ego_travel": -1}, "min_ego_travel"),
                       ({"span": [0.5, 0.5]}, "replay.span"), ({"span": [0.0, 1.2]}, "replay.span"),
                       ({"span": "0,1"}, "replay.span"), ({"span": [0.2]}, "replay.span")):
        with pytest.raises(ValueError, match=words):
            ReplayConfig(**bad)
    ReplayConfig(recordings=["biwi_eth", "uni_examples"], fold="hotel")  # eth's test scene trains hotel's fold
    with pytest.raises(ValueError, match="unknown keys"):
        EnvConfig(scenario="replay", replay={"speed": 1})
    with pytest.raises(ValueError, match="ReplayEnv"):
        CrowdEnv(scenario="replay")
    env = replay_env()
    with pytest.raises(ValueError, match="reset option recording"):
        env.reset(seed=0, options={"recording": "biwi_eth"})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(seed=0, options={"human_positions": [[0, 0]]})
    hard = ReplayEnv(replay={"ego": "pedestrian", "min_ego_travel": 500.0, "max_episode_draws": 3})
    with pytest.raises(ValueError, match="min_ego_travel=500.0"):
        hard.reset(seed=0)


def test_a_span_keeps_every_episode_inside_its_part_of_the_recordings():
    """Clips start inside the span and nobody from beyond its end appears, so training on [0, 0.75] and testing
    on [0.75, 1] share no recorded moment."""
    for span in ([0.0, 0.75], [0.75, 1.0]):
        env = replay_env(span=span, ego="pedestrian")
        durations = {rec.name: rec.duration for rec in env.recordings}
        for seed in range(12):
            _, info = env.reset(seed=seed)
            first, last = span[0] * durations[info["recording"]], span[1] * durations[info["recording"]]
            assert first <= info["clip_start"] <= last
            clip_end = info["clip_start"] + (env._clip_steps - 1) * env.config.time_step
            beyond = env._sched[np.arange(env._clip_steps) * env.config.time_step + info["clip_start"] > last + 1e-9]
            assert clip_end <= last + 1e-9 or np.isnan(beyond).all()
    env = replay_env(span=[0.75, 1.0])
    with pytest.raises(ValueError, match="replay.span"):
        env.reset(seed=0, options={"recording": "crowds_zara03", "start": 10.0})


def test_make_env_and_deepcopy():
    assert isinstance(make_env(EnvConfig(scenario="replay")), ReplayEnv)
    assert type(make_env(EnvConfig())) is CrowdEnv
    env = replay_env(mode="react")
    env.reset(seed=0)
    twin = copy.deepcopy(env)
    assert np.array_equal(env.step(5)[0]["humans"], twin.step(5)[0]["humans"])
