"""Stage-1 speed: one greedy decision (81 actions, 5 humans), an imitation epoch, an RL episode.

Run: ``.venv/bin/python -m bench.stage1_speed [--demo-episodes 20] [--rl-episodes 3]``.
Imitation-epoch time is extrapolated from the measured time per minibatch and the measured
number of states per demonstration episode to ``--epoch-episodes`` (3,000, CrowdNav's count).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from attention_rl.imitation import collect_demonstrations, imitation_epoch, make_optimizer
from attention_rl.memory import ReplayMemory
from attention_rl.networks import ValueNetwork
from attention_rl.rl import RLConfig, RLTrainer, measure_decision_ms
from crowdenv.env import CrowdEnv


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--demo-episodes", type=int, default=20)
    ap.add_argument("--epoch-episodes", type=int, default=3000)
    ap.add_argument("--rl-episodes", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    env = CrowdEnv(human_num=5)
    net = ValueNetwork()
    out: dict[str, float] = {}
    out.update(measure_decision_ms(env, net, repeats=300))

    mem = ReplayMemory(100_000, env.observation_space["humans"].shape[0])
    t0 = time.perf_counter()
    collect_demonstrations(env, args.demo_episodes, mem, gamma=0.9, seed=0)
    t1 = time.perf_counter()
    states_per_episode = len(mem) / args.demo_episodes
    out["demo_seconds_per_episode"] = (t1 - t0) / args.demo_episodes
    out["states_per_demo_episode"] = states_per_episode
    opt = make_optimizer(net.parameters(), "adam", 0.01)
    t2 = time.perf_counter()
    imitation_epoch(net, mem, opt, 100, np.random.default_rng(0), net.spec)
    t3 = time.perf_counter()
    per_batch = (t3 - t2) / np.ceil(len(mem) / 100)
    out["imitation_seconds_per_batch"] = per_batch
    batches_per_epoch = np.ceil(states_per_episode * args.epoch_episodes / 100)
    out["imitation_seconds_per_epoch_est"] = per_batch * batches_per_epoch
    out["demo_collection_seconds_est"] = out["demo_seconds_per_episode"] * args.epoch_episodes

    trainer = RLTrainer(env, net, RLConfig(seed=0), memory=mem)
    rows = [trainer.train_episode() for _ in range(args.rl_episodes)]
    out["rl_seconds_per_episode"] = float(np.mean([r["seconds_act"] + r["seconds_optimize"] for r in rows]))
    out["rl_seconds_act"] = float(np.mean([r["seconds_act"] for r in rows]))
    out["rl_seconds_optimize_100_batches"] = float(np.mean([r["seconds_optimize"] for r in rows]))
    out["rl_steps_per_episode"] = float(np.mean([r["steps"] for r in rows]))
    print(json.dumps({k: round(float(v), 4) for k, v in out.items()}, indent=1))


if __name__ == "__main__":
    main()
