"""Evaluation of stage-1 policies on fixed seeds: the trained greedy policy beside ORCA.

Every policy runs on the same episode seeds, so the scenes are identical across policies.
Metrics (CrowdNav's): success rate, collision rate, timeout rate, mean time to goal over
successes, mean cumulative discounted reward (sum_t gamma^(t dt v_pref) r_t), and discomfort
frequency (fraction of all steps closer than discomfort_dist to a human); and SocNavBench's minimum
separation (the smallest gap between the ego's circle and a human's) and path irregularity (the mean angle,
in radians, between where the ego walks and where its goal is, over the steps it moves: 0 for a straight
walk to the goal; :func:`path_irregularity`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from attention_rl.helper import EpisodeHelper, RemotePolicy, split_seeds
from attention_rl.networks import ValueNetwork
from attention_rl.obs import ego_v_pref
from attention_rl.obs_layout import EGO_GOAL, POS
from attention_rl.rl import greedy_action
from attention_rl.rl_common import EVAL_STREAM, discounted_return, env_time_step, episode_seed, step_discount

# a policy maps (env, observation) to a discrete action (int) or an ego velocity (2,)
Policy = Callable[[Any, Mapping[str, np.ndarray]], "int | np.ndarray"]


@dataclass
class EvalConfig:
    """Test or validation episodes (built by attention_rl.training from conf/stage1.yaml's ``eval``)."""

    episodes: int = 500
    seed: int = 0
    gamma: float = 0.9


def eval_seeds(config: EvalConfig) -> list[int]:
    """Seeds of a stream never used by demonstrations or RL episodes."""
    return [episode_seed(config.seed, k, EVAL_STREAM) for k in range(config.episodes)]


def greedy_policy(net: ValueNetwork, gamma: float = 0.9) -> Policy:
    net.eval()
    return lambda env, obs: greedy_action(env, net, obs, gamma)


def orca_policy() -> Policy:
    """The demonstrator: the ego walks by ORCA (with the env's demo_safety_space)."""
    return lambda env, obs: getattr(env, "unwrapped", env).demonstrator_velocity()


def path_irregularity(positions: np.ndarray, goal: np.ndarray, min_step: float = 1e-6) -> float:
    """Mean angle (rad) between each step of the ego's path (T + 1, 2) and the direction from the step's start
    to ``goal``, over the steps longer than ``min_step`` (NaN if it never moved)."""
    steps = np.diff(positions, axis=0)
    to_goal = goal[None] - positions[:-1]
    length = np.linalg.norm(steps, axis=1)
    moving = (length > min_step) & (np.linalg.norm(to_goal, axis=1) > 0)
    if not moving.any():
        return float("nan")
    cos = np.sum(steps[moving] * to_goal[moving], axis=1) / (length[moving] * np.linalg.norm(to_goal[moving], axis=1))
    return float(np.mean(np.arccos(np.clip(cos, -1.0, 1.0))))


def run_episode(env: Any, policy: Policy, seed: int, gamma: float) -> dict[str, Any]:
    """One episode; its row of per-episode results."""
    base = getattr(env, "unwrapped", env)
    obs, info = env.reset(seed=seed)
    path = [np.asarray(obs["ego"][POS], float)]
    goal = np.asarray(obs["ego"][EGO_GOAL], float)
    rewards, discomfort, min_sep = [], 0, float("inf")
    terminated = truncated = False
    event = "running"
    while not (terminated or truncated):
        a = policy(env, obs)
        if isinstance(a, (int, np.integer)):
            obs, r, terminated, truncated, info = env.step(int(a))
        else:
            obs, r, terminated, truncated, info = base.step_velocity(np.asarray(a, float))
        rewards.append(float(r))
        path.append(np.asarray(obs["ego"][POS], float))
        discomfort += int(bool(info.get("discomfort", False)))
        min_sep = min(min_sep, float(info.get("min_separation", np.inf)))
        event = str(info.get("event", "running"))
    dt = env_time_step(env)
    disc = step_discount(gamma, dt, ego_v_pref(obs))
    return {"seed": int(seed), "event": event, "steps": len(rewards), "time": len(rewards) * dt,
            "discounted_reward": discounted_return(np.asarray(rewards), disc),
            "discomfort_steps": discomfort, "min_separation": min_sep,
            "path_irregularity": path_irregularity(np.array(path), goal)}


def run_episodes(env: Any, policy: Policy, seeds: Sequence[int], gamma: float, name: str = "policy",
                 helper: EpisodeHelper | None = None, remote: RemotePolicy | None = None) -> pd.DataFrame:
    """One row per seed. With a ``helper`` process and ``remote`` (the same policy in picklable form) the second
    half of the seeds is played there meanwhile; the rows stay in seed order, as one process gives them."""
    shared = helper is not None and remote is not None
    mine, theirs = split_seeds(seeds) if shared else (list(seeds), [])
    if theirs:
        helper.submit_episodes(remote, theirs, gamma)
    rows = [run_episode(env, policy, s, gamma) for s in mine]
    df = pd.DataFrame(rows + (helper.result() if theirs else []))
    df.insert(0, "policy", name)
    return df


def summarize(episodes: pd.DataFrame) -> dict[str, float]:
    """One summary row of a policy's episodes."""
    n = len(episodes)
    ev = episodes["event"]
    success = episodes[ev == "success"]
    steps = int(episodes["steps"].sum())
    return {
        "episodes": n,
        "success_rate": float((ev == "success").mean()) if n else float("nan"),
        "collision_rate": float((ev == "collision").mean()) if n else float("nan"),
        "timeout_rate": float((ev == "timeout").mean()) if n else float("nan"),
        "mean_time_to_goal": float(success["time"].mean()) if len(success) else float("nan"),
        "mean_discounted_reward": float(episodes["discounted_reward"].mean()) if n else float("nan"),
        "discomfort_frequency": float(episodes["discomfort_steps"].sum() / steps) if steps else float("nan"),
        "mean_min_separation": (float(np.mean(np.minimum(episodes["min_separation"], 1e6)))
                                if n else float("nan")),
        "path_irregularity": (float(np.nanmean(episodes["path_irregularity"]))
                              if n and episodes["path_irregularity"].notna().any() else float("nan")),
    }


def markdown_table(df: pd.DataFrame, digits: int = 3) -> str:
    """A GitHub markdown table (no tabulate dependency)."""
    cols = [df.index.name or ""] + list(df.columns)

    def fmt(v: Any) -> str:
        if isinstance(v, (float, np.floating)):
            return "nan" if np.isnan(v) else f"{v:.{digits}f}"
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for idx, row in df.iterrows():
        lines.append("| " + " | ".join([fmt(idx)] + [fmt(v) for v in row.tolist()]) + " |")
    return "\n".join(lines) + "\n"


def evaluate(env: Any, policies: Mapping[str, Policy], seeds: Sequence[int], gamma: float = 0.9,
             out_dir: str | Path | None = None, helper: EpisodeHelper | None = None,
             remote: Mapping[str, RemotePolicy] | None = None) -> pd.DataFrame:
    """Run every policy on the same seeds; summary DataFrame (index = policy). With ``out_dir``
    writes summary.csv, summary.md and episodes.csv there. With a ``helper`` process, the policies named in
    ``remote`` (their picklable form) have half of their episodes played there (the same figures)."""
    remote = remote or {}
    per_episode = [run_episodes(env, pol, seeds, gamma, name, helper, remote.get(name))
                   for name, pol in policies.items()]
    summary = pd.DataFrame({name: summarize(df) for name, df in zip(policies, per_episode)}).T
    summary.index.name = "policy"
    summary["episodes"] = summary["episodes"].astype(int)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        summary.to_csv(out / "summary.csv")
        (out / "summary.md").write_text(markdown_table(summary))
        pd.concat(per_episode, ignore_index=True).to_csv(out / "episodes.csv", index=False)
    return summary


def evaluate_value_network(env: Any, net: ValueNetwork, config: EvalConfig = EvalConfig(),
                           out_dir: str | Path | None = None, include_orca: bool = True,
                           extra: Mapping[str, Policy] | None = None) -> pd.DataFrame:
    """The usual comparison: the trained greedy policy and the ORCA demonstrator on eval seeds."""
    policies: dict[str, Policy] = {"sarl_greedy": greedy_policy(net, config.gamma)}
    if include_orca:
        policies["orca"] = orca_policy()
    policies.update(extra or {})
    return evaluate(env, policies, eval_seeds(config), config.gamma, out_dir)
