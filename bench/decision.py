"""Time of one greedy SARL decision, by part: a benchmark helper (bench.stage1 prints it, a test checks
that it runs), kept out of the training code."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from attention_rl.networks import ValueNetwork
from attention_rl.obs import ego_v_pref
from attention_rl.rl import lookahead_features
from attention_rl.rl_common import env_time_step, step_discount


def measure_decision_ms(env: Any, net: ValueNetwork, gamma: float = 0.9, repeats: int = 200,
                        seed: int = 0, steps: int = 8) -> dict[str, float]:
    """Milliseconds of one greedy decision (median and 90th percentile): the env's look-ahead, the
    features, the network forward, and all of it (the number that must stay <= 2 ms for 81
    actions, 5 humans). Measured ``steps`` steps into an episode (so everyone moves).

    Also the process CPU time of a decision (``decision_cpu_ms``): on a machine shared with other
    jobs the wall time includes waiting for a core, the CPU time does not."""
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, *_ = env.step(int(env.action_space.n) - 1)
    net.eval()
    base = getattr(env, "unwrapped", env)
    disc = step_discount(gamma, env_time_step(env), ego_v_pref(obs))
    parts: dict[str, list[float]] = {"lookahead": [], "features": [], "network": [], "decision": [],
                                     "decision_cpu": []}
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        next_obs, rewards, terminated = base.lookahead()
        t1 = time.perf_counter()
        with torch.inference_mode():
            features = lookahead_features(next_obs, net.spec)
            t2 = time.perf_counter()
            values, _ = net(features)
        v = np.where(np.asarray(terminated, bool), 0.0, values[..., 0].numpy().astype(np.float64))
        int(np.argmax(np.asarray(rewards, np.float64) + disc * v))
        t3 = time.perf_counter()
        parts["decision_cpu"].append(time.process_time() - c0)
        parts["lookahead"].append(t1 - t0)
        parts["features"].append(t2 - t1)
        parts["network"].append(t3 - t2)
        parts["decision"].append(t3 - t0)
    out = {f"{k}_ms": float(np.median(v) * 1e3) for k, v in parts.items()}
    out.update({f"{k}_p90_ms": float(np.percentile(v, 90) * 1e3) for k, v in parts.items()})
    out["actions"] = float(len(rewards))
    out["humans"] = float(np.asarray(next_obs["mask"])[0].sum())
    return out
