"""Imitation of ORCA: value targets, demonstrations, a loss that goes down."""

import numpy as np
import pytest
import torch

from attention_rl.imitation import (
    ImitationConfig,
    collect_demonstrations,
    demonstration_episode,
    imitation_epoch,
    run_imitation,
    value_loss,
)
from attention_rl.memory import ReplayMemory
from attention_rl.networks import ValueNetwork
from attention_rl.rl_common import (
    DEMO_STREAM,
    discounted_returns,
    episode_seed,
    make_optimizer,
    step_discount,
)
from crowdenv.env import CrowdEnv

SMALL = dict(mlp1_dims=(32, 32), mlp2_dims=(32, 16), attention_dims=(32, 1), mlp3_dims=(32, 1))


@pytest.fixture()
def env():
    return CrowdEnv(human_num=2, max_humans=3, time_limit=6.0)


def test_step_discount_is_per_meter_at_v_pref():
    assert step_discount(0.9, 0.25, 1.0) == pytest.approx(0.9**0.25)
    assert step_discount(0.9, 0.25, 2.0) == pytest.approx(0.9**0.5)


def test_discounted_returns_hand_computed():
    d = 0.9**0.25
    r = np.array([0.0, -0.05, 0.0, 1.0])
    expected = [
        0 + d * -0.05 + d**2 * 0 + d**3 * 1,
        -0.05 + d**2 * 1,
        0 + d * 1,
        1.0,
    ]
    assert np.allclose(discounted_returns(r, d), expected)
    assert discounted_returns(np.zeros(0), d).shape == (0,)


def test_clean_success_value_is_gamma_to_time_remaining_times_v_pref():
    gamma, dt, v_pref, T = 0.9, 0.25, 1.0, 10
    r = np.zeros(T)
    r[-1] = 1.0
    values = discounted_returns(r, step_discount(gamma, dt, v_pref))
    t_remaining = (T - 1 - np.arange(T)) * dt
    assert np.allclose(values, gamma ** (t_remaining * v_pref))


def test_demonstration_episode_shapes(env):
    ep = demonstration_episode(env, seed=3)
    assert len(ep.observations) == ep.steps + 1 == len(ep.rewards) + 1
    assert ep.event in ("success", "collision", "timeout")
    assert ep.observations[0]["humans"].shape == (3, 5)
    # same seed, same demonstration
    again = demonstration_episode(env, seed=3)
    assert np.array_equal(again.rewards, ep.rewards)
    assert np.array_equal(again.observations[-1]["ego"], ep.observations[-1]["ego"])


def test_collect_demonstrations_stores_values(env):
    mem = ReplayMemory(1000, 3)
    stats = collect_demonstrations(env, 3, mem, gamma=0.9, seed=0)
    assert len(mem) == stats["demo_steps"] > 0
    n = len(mem)
    assert not np.isnan(mem.data["value"][:n]).any()
    # the first episode's values are its discounted returns; its last step is terminal (a timeout too)
    ep = demonstration_episode(env, episode_seed(0, 0, DEMO_STREAM))
    T = ep.steps
    d = step_discount(0.9, 0.25, 1.0)
    assert np.allclose(mem.data["value"][:T], discounted_returns(ep.rewards, d), atol=1e-6)
    assert np.allclose(mem.data["discount"][:T], d)
    assert mem.data["done"][:T].tolist() == [False] * (T - 1) + [True]
    assert np.array_equal(mem.data["next_ego"][T - 1], ep.observations[-1]["ego"])


def test_imitation_loss_decreases_on_fixed_batch(env):
    torch.manual_seed(0)
    mem = ReplayMemory(1000, 3)
    collect_demonstrations(env, 3, mem, gamma=0.9, seed=1)
    b = mem.batch(np.arange(min(len(mem), 64)))
    net = ValueNetwork(**SMALL)
    opt = make_optimizer(net.parameters(), "adam", 0.01)
    losses = []
    for _ in range(30):
        loss = value_loss(net, b["obs"], b["value"], net.spec)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]


def test_run_imitation_tiny(env):
    torch.manual_seed(0)
    net = ValueNetwork(**SMALL)
    cfg = ImitationConfig(episodes=3, epochs=2, batch_size=16, seed=0)
    res = run_imitation(env, net, cfg, capacity=500)
    assert len(res.epoch_losses) == 2 and all(np.isfinite(res.epoch_losses))
    assert len(res.memory) == res.demo_stats["demo_steps"]
    assert not net.training
    with pytest.raises(ValueError, match="optimizer"):
        make_optimizer(net.parameters(), "rmsprop", 0.1)


def test_imitation_epoch_needs_demonstrations():
    mem = ReplayMemory(10, 3)
    net = ValueNetwork(**SMALL)
    with pytest.raises(ValueError, match="demonstration"):
        opt = make_optimizer(net.parameters(), "adam", 0.01)
        imitation_epoch(net, mem, opt, 4, np.random.default_rng(0), net.spec)
