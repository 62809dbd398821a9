"""Imitation of ORCA: the value network first learns the returns of an ORCA-walking ego (CrowdNav).

Value targets are CrowdNav's: ``value_t = sum_{k >= t} gamma ** ((k - t) * dt * v_pref) * r_k``,
so a clean success reached at the last step gives ``gamma ** (t_remaining * v_pref)``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

import numpy as np
import torch
from stable_baselines3.common.logger import Logger
from torch import nn

from attention_rl.checks import require_choice, require_int, require_positive, require_range
from attention_rl.features import FeatureSpec
from attention_rl.helper import EpisodeHelper, split_seeds
from attention_rl.memory import ReplayMemory
from attention_rl.networks import ValueNetwork
from attention_rl.obs import ego_v_pref, observation_features
from attention_rl.rl_common import (
    DEMO_STREAM,
    OPTIMIZERS,
    RegressionLoss,
    discounted_returns,
    env_time_step,
    episode_seed,
    make_optimizer,
    regression_loss,
    step_discount,
)


@dataclass
class ImitationConfig:
    """Imitation settings (conf/algo/imitation/default.yaml sets them; the schema is this class)."""

    episodes: int = 3000
    epochs: int = 50
    lr: float = 0.001  # Adam at 0.01 (the number) collapses the attention MLP: see attention_rl.training.attention_spread
    optimizer: str = "adam"  # "adam" or "sgd" (CrowdNav uses SGD with momentum)
    momentum: float = 0.9  # SGD only
    batch_size: int = 100
    gamma: float = 0.9
    seed: int = 0
    log_every_epochs: int = 1
    # Probability that a demonstration step takes a uniformly random discrete action instead of ORCA's
    # velocity. Pure ORCA demonstrations only ever show the ego heading for its goal, and the greedy
    # look-ahead then exploits the value network where it never saw data (e.g. walking away from the
    # goal with the crowd behind); a few random steps cover those states with their true returns.
    random_action_prob: float = 0.0
    compile: bool = False  # the regression through torch.compile (rl_common.regression_loss)
    torch_threads: int = 0  # threads of the imitation epochs (0: the run's num_threads); the phase runs alone

    def __post_init__(self) -> None:
        require_int(self, ("episodes", "epochs", "batch_size"))
        require_int(self, ("torch_threads",), minimum=0)
        require_positive(self, ("lr",))
        require_range(self, ("gamma",), 0.0, 1.0, low_open=True)
        require_choice(self, "optimizer", OPTIMIZERS)
        if not 0.0 <= float(self.random_action_prob) < 1.0:
            raise ValueError(f"random_action_prob must be in [0, 1), got {self.random_action_prob!r}")


@dataclass
class Episode:
    observations: list[dict[str, np.ndarray]]  # T + 1
    rewards: np.ndarray  # (T,)
    events: list[str]  # (T,) info["event"] of each step
    discomfort: np.ndarray  # (T,) bool
    terminated: bool
    truncated: bool
    time_step: float
    v_pref: float

    @property
    def event(self) -> str:
        return self.events[-1] if self.events else "running"

    @property
    def steps(self) -> int:
        return len(self.rewards)


def demonstration_episode(env: Any, seed: int | None, random_action_prob: float = 0.0) -> Episode:
    """One episode in which the ego walks by ORCA (env.demonstrator_velocity via env.step_velocity),
    except for steps that take a random discrete action with probability ``random_action_prob``."""
    base = getattr(env, "unwrapped", env)
    obs, _ = env.reset(seed=seed)
    noise = np.random.default_rng(np.random.SeedSequence([0 if seed is None else int(seed), 7]))
    n_actions = int(env.action_space.n)
    observations, rewards, events, discomfort = [obs], [], [], []
    terminated = truncated = False
    while not (terminated or truncated):
        if random_action_prob > 0.0 and noise.random() < random_action_prob:
            obs, reward, terminated, truncated, info = env.step(int(noise.integers(n_actions)))
        else:
            obs, reward, terminated, truncated, info = base.step_velocity(base.demonstrator_velocity())
        observations.append(obs)
        rewards.append(float(reward))
        events.append(str(info.get("event", "running")))
        discomfort.append(bool(info.get("discomfort", False)))
    return Episode(observations, np.asarray(rewards, np.float32), events, np.asarray(discomfort, bool),
                   bool(terminated), bool(truncated), env_time_step(env), ego_v_pref(observations[0]))


def collect_demonstrations(env: Any, episodes: int, memory: ReplayMemory, gamma: float, seed: int = 0,
                           random_action_prob: float = 0.0, helper: EpisodeHelper | None = None
                           ) -> dict[str, float]:
    """Run ``episodes`` ORCA episodes into ``memory`` (with Monte-Carlo values); return their stats. With a
    ``helper`` process the second half is played there meanwhile; the memory is filled in episode order all
    the same."""
    counts = {"success": 0, "collision": 0, "timeout": 0}
    steps = 0
    seeds = [episode_seed(seed, e, DEMO_STREAM) for e in range(episodes)]
    mine, theirs = split_seeds(seeds) if helper is not None else (seeds, [])
    if theirs:
        helper.submit_demonstrations(theirs, random_action_prob)

    def in_order() -> Iterator[Episode]:  # this process's half while the helper plays its own, then the helper's
        yield from (demonstration_episode(env, s, random_action_prob) for s in mine)
        if theirs:
            yield from helper.result()

    for ep in in_order():
        disc = step_discount(gamma, ep.time_step, ep.v_pref)
        values = discounted_returns(ep.rewards, disc)
        # a timed-out demonstration ends its bootstrap too (RLConfig.timeout_terminal); imitation itself
        # regresses on the stored returns and never reads the flag
        memory.push_episode(ep.observations, ep.rewards, ep.terminated or ep.truncated, disc, values)
        counts[ep.event] = counts.get(ep.event, 0) + 1
        steps += ep.steps
    n = max(episodes, 1)
    return {"demo_episodes": float(episodes), "demo_steps": float(steps),
            **{f"demo_{k}_rate": v / n for k, v in counts.items()}}


def value_loss(net: ValueNetwork, obs: Mapping[str, torch.Tensor], targets: torch.Tensor,
               spec: FeatureSpec) -> torch.Tensor:
    values, _ = net(observation_features(obs, spec, drop_absent=True).compact())
    return nn.functional.mse_loss(values.squeeze(-1), targets)


def imitation_epoch(net: ValueNetwork, memory: ReplayMemory, optimizer: torch.optim.Optimizer,
                    batch_size: int, rng: np.random.Generator, spec: FeatureSpec,
                    loss_fn: RegressionLoss | None = None) -> float:
    """One pass over the demonstrations in memory (shuffled minibatches); mean MSE (``loss_fn``:
    rl_common.regression_loss of ``net``, compiled or not)."""
    eager = regression_loss(net)
    loss_fn = loss_fn or eager
    have = np.flatnonzero(~np.isnan(memory.data["value"][: len(memory)]))
    if have.size == 0:
        raise ValueError("no demonstration transitions (with Monte-Carlo values) in memory")
    memory.set_spec(spec)  # minibatches gather the features stored at push time
    order = torch.from_numpy(rng.permutation(have))
    values = torch.from_numpy(memory.data["value"])
    net.train()
    total = torch.zeros((), dtype=torch.float64)
    for a in range(0, order.numel(), batch_size):
        idx = order[a:a + batch_size]
        fit = loss_fn if idx.numel() == batch_size else eager  # the ragged last batch: no graph of its own
        loss = fit(memory.features_batch(idx), values.index_select(0, idx))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        total += loss.detach().double() * idx.numel()
    return float(total) / order.numel()


@dataclass
class ImitationResult:
    memory: ReplayMemory
    epoch_losses: list[float] = field(default_factory=list)
    demo_stats: dict[str, float] = field(default_factory=dict)
    seconds_collect: float = 0.0
    seconds_train: float = 0.0


def run_imitation(env: Any, net: ValueNetwork, config: ImitationConfig, memory: ReplayMemory | None = None,
                  logger: Logger | None = None, capacity: int = 100_000, helper: EpisodeHelper | None = None
                  ) -> ImitationResult:
    """Collect ``config.episodes`` ORCA demonstrations (half of them in the ``helper`` process, if given), then
    fit ``net`` to their values for ``config.epochs`` epochs (MSE). The memory is returned so RL can keep the
    demonstrations."""
    spec = net.spec
    if memory is None:
        memory = ReplayMemory(capacity, env.observation_space["humans"].shape[0], spec=spec)
    t0 = time.perf_counter()
    stats = collect_demonstrations(env, config.episodes, memory, config.gamma, config.seed,
                                   config.random_action_prob, helper)
    t1 = time.perf_counter()
    optimizer = make_optimizer(net.parameters(), config.optimizer, config.lr, config.momentum)
    loss_fn = regression_loss(net, config.compile)
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 11]))
    losses = []
    run_threads = torch.get_num_threads()
    torch.set_num_threads(config.torch_threads or run_threads)
    try:
        for epoch in range(config.epochs):
            losses.append(imitation_epoch(net, memory, optimizer, config.batch_size, rng, spec, loss_fn))
            if logger is not None and (epoch + 1) % max(1, config.log_every_epochs) == 0:
                logger.record("imitation/epoch", epoch + 1)
                logger.record("imitation/loss", losses[-1])
                logger.dump(epoch + 1)
    finally:
        torch.set_num_threads(run_threads)
    t2 = time.perf_counter()
    if logger is not None:
        for k, v in stats.items():
            logger.record(f"imitation/{k}", v)
        logger.record("imitation/seconds_collect", t1 - t0)
        logger.record("imitation/seconds_train", t2 - t1)
        logger.dump(config.epochs)
    net.eval()
    return ImitationResult(memory, losses, stats, t1 - t0, t2 - t1)
