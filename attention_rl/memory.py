"""Replay memory of transitions (s, r, s', done) stored as raw observations.

Raw observations (9 + 6 * max_humans numbers) are ~10x smaller than their Features (the 4x4x3
maps of every neighbour), so 100,000 transitions fit in ~60 MB and a checkpoint stays small;
features are recomputed per minibatch (well under a millisecond for 100 states).
Demonstrations and RL experience share the memory, as in CrowdNav; demonstrations also carry
their Monte-Carlo value (the imitation target), RL transitions carry NaN there.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import torch
from torch import Tensor

OBS_KEYS = ("ego", "humans", "mask")


def stack_obs(observations: list[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """List of single observations -> dict of arrays with a leading dim."""
    return {k: np.stack([np.asarray(o[k]) for o in observations]) for k in OBS_KEYS}


class ReplayMemory:
    """Fixed-capacity ring buffer; vectorised pushes of whole episodes."""

    def __init__(self, capacity: int, max_humans: int, ego_dim: int = 9, human_dim: int = 5) -> None:
        if capacity < 1:
            raise ValueError(f"ReplayMemory capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.max_humans = int(max_humans)
        c, h = self.capacity, self.max_humans
        self.data: dict[str, np.ndarray] = {
            "ego": np.zeros((c, ego_dim), np.float32),
            "humans": np.zeros((c, h, human_dim), np.float32),
            "mask": np.zeros((c, h), bool),
            "next_ego": np.zeros((c, ego_dim), np.float32),
            "next_humans": np.zeros((c, h, human_dim), np.float32),
            "next_mask": np.zeros((c, h), bool),
            "reward": np.zeros(c, np.float32),
            "discount": np.zeros(c, np.float32),  # gamma ** (dt * v_pref) of this step
            "done": np.zeros(c, bool),  # terminated (not truncated): no bootstrap from s'
            "value": np.full(c, np.nan, np.float32),  # Monte-Carlo return when known
        }
        self.position = 0  # next slot to write
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def push(self, obs: Mapping[str, np.ndarray], rewards: np.ndarray, next_obs: Mapping[str, np.ndarray],
             dones: np.ndarray, discounts: np.ndarray | float, values: np.ndarray | None = None) -> None:
        """Push n transitions at once: obs/next_obs dicts with leading dim n, rewards/dones (n,)."""
        rewards = np.asarray(rewards, np.float32).reshape(-1)
        n = rewards.shape[0]
        if n == 0:
            return
        if n > self.capacity:  # keep only the newest
            sl = slice(n - self.capacity, n)
            obs = {k: np.asarray(obs[k])[sl] for k in OBS_KEYS}
            next_obs = {k: np.asarray(next_obs[k])[sl] for k in OBS_KEYS}
            rewards, dones = rewards[sl], np.asarray(dones).reshape(-1)[sl]
            discounts = np.broadcast_to(np.asarray(discounts, np.float32), (n,))[sl]
            values = None if values is None else np.asarray(values).reshape(-1)[sl]
            n = self.capacity
        idx = (self.position + np.arange(n)) % self.capacity
        for k in OBS_KEYS:
            a, b = np.asarray(obs[k]), np.asarray(next_obs[k])
            if a.shape[0] != n or b.shape[0] != n:
                raise ValueError(f"obs[{k!r}] leading dims {a.shape[0]}, {b.shape[0]} != {n} rewards")
            self.data[k][idx] = a
            self.data["next_" + k][idx] = b
        self.data["reward"][idx] = rewards
        self.data["done"][idx] = np.asarray(dones, bool).reshape(-1)
        self.data["discount"][idx] = np.broadcast_to(np.asarray(discounts, np.float32), (n,))
        self.data["value"][idx] = np.nan if values is None else np.asarray(values, np.float32).reshape(-1)
        self.position = int((self.position + n) % self.capacity)
        self.size = int(min(self.capacity, self.size + n))

    def push_episode(self, observations: list[Mapping[str, np.ndarray]], rewards: np.ndarray,
                     terminated: bool, discount: float, values: np.ndarray | None = None) -> None:
        """An episode of T steps: T+1 observations, T rewards; only the last step can be terminal."""
        T = len(rewards)
        if len(observations) != T + 1:
            raise ValueError(f"push_episode needs T+1={T + 1} observations, got {len(observations)}")
        obs = stack_obs(observations)
        dones = np.zeros(T, bool)
        if T:
            dones[-1] = bool(terminated)
        self.push({k: v[:-1] for k, v in obs.items()}, rewards, {k: v[1:] for k, v in obs.items()}, dones,
                  discount, values)

    def sample_indices(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        if self.size == 0:
            raise ValueError("cannot sample from an empty ReplayMemory")
        return rng.integers(0, self.size, size=batch_size)

    def batch(self, indices: np.ndarray, device: torch.device | str = "cpu") -> dict[str, Tensor]:
        """Torch tensors of the selected transitions; 'obs' and 'next_obs' are observation dicts."""
        d = {k: torch.from_numpy(v[indices]).to(device) for k, v in self.data.items()}
        return {
            "obs": {k: d[k] for k in OBS_KEYS},
            "next_obs": {k: d["next_" + k] for k in OBS_KEYS},
            "reward": d["reward"], "discount": d["discount"], "done": d["done"], "value": d["value"],
        }

    def state_dict(self) -> dict:
        """Tensors and ints only (checkpoints load with weights_only=True); only the filled part."""
        n = self.size
        return {"capacity": self.capacity, "max_humans": self.max_humans, "position": self.position,
                "size": n, "data": {k: torch.from_numpy(v[:n].copy()) for k, v in self.data.items()}}

    def load_state_dict(self, state: Mapping) -> None:
        if int(state["capacity"]) != self.capacity or int(state["max_humans"]) != self.max_humans:
            raise ValueError(f"memory checkpoint has capacity {state['capacity']}, max_humans "
                             f"{state['max_humans']}; this memory has {self.capacity}, {self.max_humans}")
        n = int(state["size"])
        for k, v in state["data"].items():
            self.data[k][:n] = v.numpy()
        self.size, self.position = n, int(state["position"])

    @classmethod
    def from_state_dict(cls, state: Mapping) -> "ReplayMemory":
        data = state["data"]
        mem = cls(int(state["capacity"]), int(state["max_humans"]), data["ego"].shape[-1],
                  data["humans"].shape[-1])
        mem.load_state_dict(state)
        return mem
