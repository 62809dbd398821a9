"""Second algorithm: SB3's DQN with the same attention scorer as features extractor.

The Q network is ``AttentionExtractor -> MLP(net_arch) -> 81 Q values``; its scorer is
warm-started from the imitation network's scorer (state dict copied into both the online and
the target Q network), so both algorithms start from the same attention.
SB3's gamma is per step: the config's gamma (per meter at v_pref, CrowdNav's convention) is
converted to ``gamma ** (dt * v_pref)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.logger import Logger

from attention_rl.features import FeatureSpec
from attention_rl.imitation import env_time_step, step_discount
from attention_rl.networks import (
    DEFAULT_ATTENTION,
    DEFAULT_MLP1,
    DEFAULT_MLP2,
    AttentionExtractor,
    AttentionScorer,
    ValueNetwork,
)


@dataclass
class DQNConfig:
    """Mirrored by conf/algo/dqn.yaml."""

    total_timesteps: int = 200_000
    learning_rate: float = 1e-3
    buffer_size: int = 100_000
    learning_starts: int = 1000
    batch_size: int = 100
    gamma: float = 0.9  # per meter at v_pref (converted to per step)
    train_freq: int = 1
    gradient_steps: int = 1
    target_update_interval: int = 2000  # environment steps (~50 episodes of ~40 steps)
    exploration_fraction: float = 0.25
    exploration_initial_eps: float = 0.5
    exploration_final_eps: float = 0.1
    max_grad_norm: float = 10.0
    net_arch: tuple[int, ...] = (150, 100, 100)
    mlp1_dims: tuple[int, ...] = DEFAULT_MLP1
    mlp2_dims: tuple[int, ...] = DEFAULT_MLP2
    attention_dims: tuple[int, ...] = DEFAULT_ATTENTION
    seed: int = 0
    verbose: int = 0
    device: str = "cpu"


def _scorer_state(source: ValueNetwork | AttentionScorer | Mapping[str, torch.Tensor]
                  ) -> Mapping[str, torch.Tensor]:
    if isinstance(source, ValueNetwork):
        return source.scorer.state_dict()
    if isinstance(source, AttentionScorer):
        return source.state_dict()
    return source


def make_dqn(env: Any, config: DQNConfig = DQNConfig(), warm_start: Any = None,
             spec: FeatureSpec = FeatureSpec(), tensorboard_log: str | None = None) -> DQN:
    """An SB3 DQN over CrowdEnv with AttentionExtractor; ``warm_start`` = a ValueNetwork, an
    AttentionScorer or a scorer state dict whose weights seed the extractor's scorer."""
    v_pref = float(getattr(getattr(env, "unwrapped", env), "config").ego_v_pref)
    model = DQN(
        "MultiInputPolicy", env,
        learning_rate=config.learning_rate, buffer_size=config.buffer_size,
        learning_starts=config.learning_starts, batch_size=config.batch_size,
        gamma=step_discount(config.gamma, env_time_step(env), v_pref),
        train_freq=config.train_freq, gradient_steps=config.gradient_steps,
        target_update_interval=config.target_update_interval,
        exploration_fraction=config.exploration_fraction,
        exploration_initial_eps=config.exploration_initial_eps,
        exploration_final_eps=config.exploration_final_eps,
        max_grad_norm=config.max_grad_norm, tensorboard_log=tensorboard_log, verbose=config.verbose,
        seed=config.seed, device=config.device,
        policy_kwargs={
            "features_extractor_class": AttentionExtractor,
            "features_extractor_kwargs": {"spec": spec, "mlp1_dims": tuple(config.mlp1_dims),
                                          "mlp2_dims": tuple(config.mlp2_dims),
                                          "attention_dims": tuple(config.attention_dims)},
            "net_arch": list(config.net_arch),
        },
    )
    if warm_start is not None:
        state = _scorer_state(warm_start)
        for q in (model.q_net, model.q_net_target):
            q.features_extractor.scorer.load_state_dict(state)
    return model


def train_dqn(env: Any, config: DQNConfig = DQNConfig(), warm_start: Any = None, logger: Logger | None = None,
              spec: FeatureSpec = FeatureSpec()) -> DQN:
    """Make (warm-started) and train the DQN for config.total_timesteps; returns the model."""
    model = make_dqn(env, config, warm_start, spec)
    if logger is not None:
        model.set_logger(logger)
    model.learn(total_timesteps=config.total_timesteps)
    return model


def dqn_scorer(model: DQN) -> AttentionScorer:
    """The trained DQN's attention scorer (for export_scorer)."""
    return model.q_net.features_extractor.scorer


def dqn_policy(model: DQN):
    """Greedy DQN policy for attention_rl.evaluate (same (env, obs) -> action signature)."""
    def act(env: Any, obs: Mapping[str, np.ndarray]) -> int:
        action, _ = model.predict({k: np.asarray(v) for k, v in obs.items()}, deterministic=True)
        return int(np.asarray(action).reshape(-1)[0])

    return act
