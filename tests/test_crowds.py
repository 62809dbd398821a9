"""ORCA crowds like ETH/UCY's (EnvConfig.crowd): recorded speeds, standing people, groups."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdenv.crowds import CrowdConfig, recorded_speeds
from crowdenv.env import CrowdEnv, EnvConfig

RAW = Path(__file__).resolve().parents[1] / "predictor" / "datasets" / "eth_ucy" / "all_data"


def test_recorded_speeds_are_the_windows_of_the_raw_file():
    """8 s windows (20 frames, every 10 frames) of every track with no frame missing: path length / 7.6 s,
    computed here from the text file with a plain loop."""
    raw = np.loadtxt(RAW / "crowds_zara03.txt")
    frames = np.unique(raw[:, 0])
    step = np.min(np.diff(frames))
    index = ((raw[:, 0] - frames[0]) / step).round().astype(int)
    n_frames = index.max() + 1
    want = []
    for start in range(0, n_frames - 20 + 1, 10):
        for ped in np.unique(raw[:, 1]):
            rows = raw[(raw[:, 1] == ped) & (index >= start) & (index < start + 20)]
            if len(rows) == 20:
                rows = rows[np.argsort(rows[:, 0])]
                want.append(np.linalg.norm(np.diff(rows[:, 2:4], axis=0), axis=1).sum() / (19 * 0.4))
    got = recorded_speeds(("crowds_zara03",))
    assert len(got) == len(want) and np.allclose(np.sort(got), np.sort(want), atol=1e-9)


def real_crowd(**crowd) -> CrowdEnv:
    return CrowdEnv(scenario="square_crossing", square_width=14.0, human_num=(10, 20), max_humans=20,
                    crowd={"speeds": "recorded", **crowd})


def test_standing_humans_and_speeds_follow_the_recordings():
    speeds = recorded_speeds(("uni_examples", "crowds_zara03"))
    share = float((speeds < 0.15).mean())
    env = real_crowd()
    v, standing = [], []
    for seed in range(40):
        env.reset(seed=seed)
        v.append(env._h_vpref.copy())
        still = env._h_vpref == 0
        assert np.allclose(env.human_goals[still], env.human_positions[still])  # no goal but where it is
        env.step(0)
        assert np.allclose(env.world.velocities[1:][still], 0.0)  # they stand
        standing.append(still)
    v, standing = np.concatenate(v), np.concatenate(standing)
    assert abs(standing.mean() - share) < 0.06  # ~600 draws of a ~14 % share
    assert set(np.round(v[~standing], 9)) <= set(np.round(speeds, 9))  # every walker's speed is a recorded one
    env = real_crowd(standing_share=0.5)
    stand = []
    for seed in range(30):
        env.reset(seed=seed)
        stand.append(env._h_vpref == 0)
    assert 0.4 < np.concatenate(stand).mean() < 0.6


def test_groups_walk_side_by_side_to_a_shared_goal():
    env = real_crowd(group_share=1.0, group_size=[2, 2], group_spacing=0.75, standing_share=0.0)
    found = 0
    for seed in range(10):
        env.reset(seed=seed)
        p, g, v = env.human_positions, env.human_goals, env._h_vpref
        offset_start = p[:, None] - p[None]
        offset_goal = g[:, None] - g[None]
        same = (np.linalg.norm(offset_start - offset_goal, axis=-1) < 1e-9) & \
            (np.abs(np.linalg.norm(offset_start, axis=-1) - 0.75) < 1e-9)
        for i, j in zip(*np.nonzero(np.triu(same, 1))):
            found += 1
            assert v[i] == v[j]  # the leader's speed
            heading = g[i] - p[i]
            assert abs(np.dot(p[j] - p[i], heading)) < 1e-6 * np.linalg.norm(heading)  # beside, not behind
    assert found >= 20


def test_crowd_settings_are_checked_and_the_default_leaves_crowdnav():
    for bad, words in (({"speeds": "fast"}, "crowd.speeds"), ({"group_share": 1.5}, "group_share"),
                       ({"group_size": [1, 2]}, "group_size"), ({"recordings": ["biwi_eth"]}, "fold"),
                       ({"standing_share": -0.1}, "standing_share")):
        with pytest.raises(ValueError, match=words):
            CrowdConfig(**bad)
    with pytest.raises(ValueError, match="unknown keys"):
        EnvConfig(crowd={"density": 2})
    a, b = CrowdEnv(human_num=5), CrowdEnv(human_num=5, crowd={})
    assert np.array_equal(a.reset(seed=3)[0]["humans"], b.reset(seed=3)[0]["humans"])
    c, d = real_crowd(group_share=0.5), real_crowd(group_share=0.5)
    assert np.array_equal(c.reset(seed=4)[0]["humans"], d.reset(seed=4)[0]["humans"])
