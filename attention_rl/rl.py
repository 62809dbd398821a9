"""Value-based RL with one-step look-ahead (CrowdNav's SARL training after imitation).

A decision evaluates all candidate actions at once: ``env.lookahead`` returns the 81 next
observations, rewards and terminal flags; one batched forward pass gives V(s') and the greedy
action maximises ``r + gamma ** (dt * v_pref) * V(s')`` (V(s') counted as 0 when the look-ahead
state is terminal, as in the training target). Training regresses V(s) on the TD target
``r + gamma ** (dt * v_pref) * V_target(s')`` (0 bootstrap when terminated) from a replay memory.
Optimizer: SGD with momentum 0.9 by default, as CrowdNav (``optimizer="adam"`` switches).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import random
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.utils import LinearSchedule, set_random_seed
from torch import nn

from attention_rl.imitation import (
    RL_STREAM,
    discounted_return,
    env_time_step,
    episode_seed,
    make_optimizer,
    step_discount,
)
from attention_rl.memory import ReplayMemory
from attention_rl.networks import ValueNetwork
from attention_rl.obs import observation_features
from attention_rl.scorer import atomic_torch_save, plain


@dataclass
class RLConfig:
    """Mirrored by conf/algo/sarl.yaml (RL part). Numbers are CrowdNav's defaults."""

    episodes: int = 10_000
    epsilon_start: float = 0.5
    epsilon_end: float = 0.1
    epsilon_decay_episodes: int = 5000
    lr: float = 0.001
    optimizer: str = "sgd"  # "sgd" (momentum, CrowdNav) or "adam"
    momentum: float = 0.9
    gamma: float = 0.9
    capacity: int = 100_000
    batches_per_episode: int = 100
    batch_size: int = 100
    target_update_episodes: int = 50
    mask_terminal_lookahead: bool = True  # V(s') := 0 for terminal look-ahead states in decisions
    seed: int = 0
    log_every_episodes: int = 10
    checkpoint_every_episodes: int = 0  # 0 = only when asked
    torch_threads: int = 1  # decisions are tiny: more threads cost more than they give


def make_logger(folder: str | os.PathLike | None, formats: tuple[str, ...] = ("stdout", "csv", "tensorboard")
                ) -> Logger:
    """SB3 logger writing to ``folder`` (no output at all when folder is None)."""
    if folder is None:
        return Logger(folder=None, output_formats=[])
    return configure(str(folder), list(formats))


def epsilon_schedule(config: RLConfig) -> LinearSchedule:
    """Linear from epsilon_start to epsilon_end over the first epsilon_decay_episodes, then flat.

    SB3's ``LinearSchedule`` (the non-deprecated form of ``get_linear_fn``) over
    progress_remaining = 1 - episode / epsilon_decay_episodes."""
    return LinearSchedule(config.epsilon_start, config.epsilon_end, 1.0)


def epsilon_at(config: RLConfig, episode: int) -> float:
    progress_remaining = 1.0 - episode / max(1, config.epsilon_decay_episodes)
    return float(epsilon_schedule(config)(max(0.0, progress_remaining)))


def td_targets(target_net: ValueNetwork, batch: dict[str, Any]) -> torch.Tensor:
    """r + gamma ** (dt v_pref) * V_target(s'), without bootstrap where the step terminated."""
    with torch.no_grad():
        features = observation_features(batch["next_obs"], target_net.spec, drop_absent=True).compact()
        v_next, _ = target_net(features)
        return batch["reward"] + batch["discount"] * v_next[..., 0] * (~batch["done"]).to(torch.float32)


@torch.inference_mode()
def lookahead_q(env: Any, net: ValueNetwork, obs: dict[str, np.ndarray], gamma: float,
                mask_terminal: bool = True) -> np.ndarray:
    """(A,) one-step look-ahead values r + discount * V(s') of every action, one forward pass."""
    base = getattr(env, "unwrapped", env)
    next_obs, rewards, terminated = base.lookahead()
    disc = step_discount(gamma, env_time_step(env), float(obs["ego"][7]))
    t_obs = {k: torch.as_tensor(np.asarray(v)) for k, v in next_obs.items()}
    values, _ = net(observation_features(t_obs, net.spec, drop_absent=True).compact())
    v = values[..., 0].numpy().astype(np.float64)
    if mask_terminal:
        v = np.where(np.asarray(terminated, bool), 0.0, v)
    return np.asarray(rewards, np.float64) + disc * v


def greedy_action(env: Any, net: ValueNetwork, obs: dict[str, np.ndarray], gamma: float,
                  mask_terminal: bool = True) -> int:
    """argmax over actions of the look-ahead value (ties -> lowest index)."""
    was_training = net.training
    net.eval()
    q = lookahead_q(env, net, obs, gamma, mask_terminal)
    net.train(was_training)
    return int(np.argmax(q))


class RLTrainer:
    """Epsilon-greedy episodes, replay, TD regression, target network; checkpoint/resume."""

    def __init__(self, env: Any, net: ValueNetwork, config: RLConfig, memory: ReplayMemory | None = None,
                 logger: Logger | None = None) -> None:
        self.env = env
        self.config = config
        set_random_seed(config.seed)
        torch.set_num_threads(max(1, config.torch_threads))
        self.net = net
        self.target_net = copy.deepcopy(net).eval()
        self.optimizer = make_optimizer(net.parameters(), config.optimizer, config.lr, config.momentum)
        max_humans = env.observation_space["humans"].shape[0]
        if memory is None:
            memory = ReplayMemory(config.capacity, max_humans)
        elif memory.capacity != config.capacity:  # demonstrations carried over into an RL-sized memory
            bigger = ReplayMemory(config.capacity, max_humans)
            n = len(memory)
            order = (memory.position - n + np.arange(n)) % memory.capacity  # oldest first
            b = {k: v[order] for k, v in memory.data.items()}
            keys = ("ego", "humans", "mask")
            bigger.push({k: b[k] for k in keys}, b["reward"], {k: b["next_" + k] for k in keys}, b["done"],
                        b["discount"], b["value"])
            memory = bigger
        self.memory = memory
        self.logger = logger if logger is not None else make_logger(None)
        self.rng = np.random.default_rng(np.random.SeedSequence([config.seed, 22]))
        self.episode = 0
        self.history: list[dict[str, float]] = []
        self.action_space_n = int(env.action_space.n)

    # -- acting -----------------------------------------------------------------------------

    def act(self, obs: dict[str, np.ndarray], epsilon: float) -> int:
        """Epsilon-greedy: a uniform random action with probability epsilon, else the greedy one."""
        if self.rng.random() < epsilon:
            return int(self.rng.integers(self.action_space_n))
        return greedy_action(self.env, self.net, obs, self.config.gamma, self.config.mask_terminal_lookahead)

    def run_episode(self, epsilon: float, seed: int | None) -> dict[str, Any]:
        """Play one episode (pushes it into memory); returns its summary."""
        obs, _ = self.env.reset(seed=seed)
        observations, rewards = [obs], []
        terminated = truncated = False
        event, discomfort_steps = "running", 0
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = self.env.step(self.act(obs, epsilon))
            observations.append(obs)
            rewards.append(float(reward))
            event = str(info.get("event", "running"))
            discomfort_steps += int(bool(info.get("discomfort", False)))
        disc = step_discount(self.config.gamma, env_time_step(self.env), float(observations[0]["ego"][7]))
        r = np.asarray(rewards, np.float32)
        self.memory.push_episode(observations, r, bool(terminated), disc)
        return {"event": event, "steps": len(rewards), "time": len(rewards) * env_time_step(self.env),
                "reward": float(r.sum()), "discounted_return": discounted_return(r, disc),
                "discomfort_steps": discomfort_steps}

    # -- learning ---------------------------------------------------------------------------

    def optimize(self, batches: int | None = None) -> float:
        """``batches`` minibatches of TD regression; mean loss (nan if memory is empty)."""
        cfg = self.config
        n_batches = cfg.batches_per_episode if batches is None else batches
        if len(self.memory) == 0 or n_batches == 0:
            return float("nan")
        self.net.train()
        total = 0.0
        for _ in range(n_batches):
            b = self.memory.batch(self.memory.sample_indices(cfg.batch_size, self.rng))
            target = td_targets(self.target_net, b)
            values, _ = self.net(observation_features(b["obs"], self.net.spec, drop_absent=True).compact())
            loss = nn.functional.mse_loss(values[..., 0], target)
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            total += loss.item()
        self.net.eval()
        return total / n_batches

    def update_target(self) -> None:
        self.target_net.load_state_dict(self.net.state_dict())

    def train_episode(self) -> dict[str, Any]:
        """One RL episode: act, store, optimise, maybe refresh the target network, log."""
        cfg = self.config
        eps = epsilon_at(cfg, self.episode)
        t0 = time.perf_counter()
        summary = self.run_episode(eps, episode_seed(cfg.seed, self.episode, RL_STREAM))
        t1 = time.perf_counter()
        loss = self.optimize()
        t2 = time.perf_counter()
        self.episode += 1
        if self.episode % max(1, cfg.target_update_episodes) == 0:
            self.update_target()
        row = {"episode": self.episode, "epsilon": eps, "loss": loss, "seconds_act": t1 - t0,
               "seconds_optimize": t2 - t1, "memory": len(self.memory), **summary}
        self.history.append({k: (float(v) if not isinstance(v, str) else v) for k, v in row.items()})
        self._log()
        return row

    def _log(self) -> None:
        every = max(1, self.config.log_every_episodes)
        if self.episode % every:
            return
        recent = self.history[-every:]
        events = [h["event"] for h in recent]
        self.logger.record("rl/episode", self.episode)
        self.logger.record("rl/epsilon", recent[-1]["epsilon"])
        self.logger.record("rl/loss", float(np.nanmean([h["loss"] for h in recent])))
        for ev in ("success", "collision", "timeout"):
            self.logger.record(f"rl/{ev}_rate", events.count(ev) / len(events))
        self.logger.record("rl/discounted_return", float(np.mean([h["discounted_return"] for h in recent])))
        self.logger.record("rl/seconds_per_episode",
                           float(np.mean([h["seconds_act"] + h["seconds_optimize"] for h in recent])))
        self.logger.dump(self.episode)

    def train(self, episodes: int | None = None, checkpoint_path: str | os.PathLike | None = None
              ) -> list[dict[str, Any]]:
        """Train until ``self.episode`` reaches ``episodes`` (default config.episodes): resumable."""
        end = self.config.episodes if episodes is None else episodes
        every = self.config.checkpoint_every_episodes
        while self.episode < end:
            self.train_episode()
            if checkpoint_path is not None and every and self.episode % every == 0:
                self.checkpoint(checkpoint_path)
        if checkpoint_path is not None:
            self.checkpoint(checkpoint_path)
        return self.history

    # -- checkpoints ------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly: tensors, dicts, lists, numbers, strings only."""
        return {
            "config": plain(dataclasses.asdict(self.config)),
            "net_sizes": plain(self.net.sizes()),
            "net": self.net.state_dict(),
            "target_net": self.target_net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "episode": self.episode,
            "rng": {"numpy_trainer": plain(self.rng.bit_generator.state),
                    "numpy_global": plain(_np_global_state()),
                    "python": plain(random.getstate()),
                    "torch": torch.get_rng_state()},
            "memory": self.memory.state_dict(),
            "history": plain(self.history),
        }

    def checkpoint(self, path: str | os.PathLike) -> None:
        """Written atomically (temporary file + os.replace): a crash never leaves half a checkpoint."""
        atomic_torch_save(self.state_dict(), path)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        self.target_net.load_state_dict(state["target_net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.episode = int(state["episode"])
        self.rng.bit_generator.state = dict(state["rng"]["numpy_trainer"])
        np.random.set_state(_np_tuple(state["rng"]["numpy_global"]))
        random.setstate(_py_tuple(state["rng"]["python"]))
        torch.set_rng_state(state["rng"]["torch"])
        self.memory.load_state_dict(state["memory"])
        self.history = list(state["history"])

    def resume(self, path: str | os.PathLike) -> None:
        """Load a checkpoint written by :meth:`checkpoint` (weights_only: no code runs)."""
        state = torch.load(Path(path), map_location="cpu", weights_only=True)
        self.load_state_dict(state)


def _np_global_state() -> dict:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"name": name, "keys": torch.from_numpy(np.asarray(keys, np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached": float(cached)}


def _np_tuple(d: dict) -> tuple:
    return (d["name"], d["keys"].numpy().astype(np.uint32), d["pos"], d["has_gauss"], d["cached"])


def _py_tuple(state: Any) -> tuple:
    return (state[0], tuple(state[1]), state[2])


def measure_decision_ms(env: Any, net: ValueNetwork, gamma: float = 0.9, repeats: int = 200,
                        seed: int = 0) -> dict[str, float]:
    """Median milliseconds of one greedy decision: the env's look-ahead, the features + network
    forward, and both together (the number that must stay <= 2 ms for 81 actions, 5 humans).

    Also the process CPU time of a decision (``decision_cpu_ms``): on a machine shared with other
    jobs the wall time includes waiting for a core, the CPU time does not."""
    obs, _ = env.reset(seed=seed)
    net.eval()
    look, model, total, cpu = [], [], [], []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        next_obs, rewards, terminated = getattr(env, "unwrapped", env).lookahead()
        t1 = time.perf_counter()
        with torch.inference_mode():
            t_obs = {k: torch.as_tensor(np.asarray(v)) for k, v in next_obs.items()}
            values, _ = net(observation_features(t_obs, net.spec, drop_absent=True).compact())
            disc = step_discount(gamma, env_time_step(env), float(obs["ego"][7]))
            v = np.where(terminated, 0.0, values[..., 0].numpy())
            int(np.argmax(np.asarray(rewards) + disc * v))
        t2 = time.perf_counter()
        cpu.append(time.process_time() - c0)
        look.append(t1 - t0)
        model.append(t2 - t1)
        total.append(t2 - t0)
    ms = lambda x: float(np.median(x) * 1e3)  # noqa: E731
    return {"lookahead_ms": ms(look), "network_ms": ms(model), "decision_ms": ms(total),
            "decision_cpu_ms": ms(cpu), "actions": float(len(rewards))}
