"""Soak run of the crowd environment: many random episodes, no exception, no NaN, ORCA overlap rate.

Run as ``python -m bench.soak [--episodes 10000] [--seed 0] [--json out.json]``. Each episode draws a
scenario (circle / square crossing), a crowd size in 1..20, a visible or invisible ego and whether the
ego moves by a random discrete action or a random continuous velocity (``step_velocity``), then plays
to the end. Every observation is checked for non-finite values and for leaving its declared space.

Reported: episodes/s and steps/s; outcome counts; and, for the humans (who walk by ORCA), the fraction
of steps in which any pair of humans is closer than the sum of their radii, the worst overlap depth
(sum of radii - centre distance, m) and where it happened, overall and by scenario and crowd size.
This is a benchmark, not a test: it prints figures and exits non-zero only if an episode failed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from crowdenv.env import CrowdEnv, EnvConfig

SCENARIOS = ("circle_crossing", "square_crossing")
MAX_HUMANS = 20
SIZE_BUCKETS = ((1, 5), (6, 10), (11, 15), (16, 20))
# The default circle (4 m, CrowdNav's 5 humans) cannot hold 20 humans and their goals 0.8 m apart:
# the soak scales the area with the crowd so that every drawn episode is feasible.
CIRCLE_RADIUS_PER_HUMAN = 0.45
SQUARE_WIDTH_PER_HUMAN = 0.6
CONTINUOUS_FRACTION = 0.2  # episodes whose ego moves by step_velocity


@dataclass
class Tally:
    episodes: int = 0
    steps: int = 0
    overlap_steps: int = 0
    worst_depth: float = 0.0
    worst_where: str = ""
    events: dict = field(default_factory=dict)

    def add_step(self, depth: float, where: str) -> None:
        self.steps += 1
        if depth > 0:
            self.overlap_steps += 1
            if depth > self.worst_depth:
                self.worst_depth, self.worst_where = depth, where

    def merge_episode(self, event: str) -> None:
        self.episodes += 1
        self.events[event] = self.events.get(event, 0) + 1

    def row(self) -> dict:
        return {"episodes": self.episodes, "steps": self.steps,
                "overlap_step_fraction": self.overlap_steps / max(self.steps, 1),
                "worst_overlap_m": self.worst_depth, "worst_at": self.worst_where, "events": dict(self.events)}


def max_overlap(positions: np.ndarray, radii: np.ndarray) -> float:
    """Largest r_i + r_j - |p_i - p_j| over pairs of humans (<= 0 when nobody overlaps)."""
    if len(positions) < 2:
        return 0.0
    d = np.linalg.norm(positions[:, None] - positions[None], axis=-1)
    depth = radii[:, None] + radii[None] - d
    np.fill_diagonal(depth, -np.inf)
    return float(depth.max())


def check_observation(obs: dict, space, where: str) -> None:
    for key, value in obs.items():
        arr = np.asarray(value)
        if not np.all(np.isfinite(arr)):
            raise FloatingPointError(f"{where}: non-finite value in observation[{key!r}]: {arr.tolist()}")
    if not space.contains(obs):
        raise ValueError(f"{where}: observation outside its declared space")


def make_envs() -> dict[tuple[str, int, bool], CrowdEnv]:
    envs = {}
    for scenario in SCENARIOS:
        for n in range(1, MAX_HUMANS + 1):
            for visible in (True, False):
                cfg = EnvConfig(scenario=scenario, human_num=n, max_humans=MAX_HUMANS, ego_visible=visible,
                                circle_radius=max(4.0, CIRCLE_RADIUS_PER_HUMAN * (n + 1)),
                                square_width=max(10.0, SQUARE_WIDTH_PER_HUMAN * (n + 1)))
                envs[(scenario, n, visible)] = CrowdEnv(cfg)
    return envs


def bucket(n: int) -> str:
    lo, hi = next(b for b in SIZE_BUCKETS if b[0] <= n <= b[1])
    return f"{lo}-{hi} humans"


def run(episodes: int, seed: int, progress_every: int = 1000) -> dict:
    rng = np.random.default_rng(seed)
    envs = make_envs()
    total = Tally()
    groups: dict[str, Tally] = {k: Tally() for k in (*SCENARIOS, *(bucket(lo) for lo, _ in SIZE_BUCKETS),
                                                     "ego visible", "ego invisible")}
    failures: list[str] = []
    t0 = time.perf_counter()
    for episode in range(episodes):
        scenario = SCENARIOS[int(rng.integers(len(SCENARIOS)))]
        n = int(rng.integers(1, MAX_HUMANS + 1))
        visible = bool(rng.integers(2))
        continuous = bool(rng.random() < CONTINUOUS_FRACTION)
        env = envs[(scenario, n, visible)]
        env.action_space.seed(int(rng.integers(2**31)))
        label = f"episode {episode} ({scenario}, {n} humans, ego {'visible' if visible else 'invisible'}, " \
                f"{'continuous' if continuous else 'discrete'})"
        keys = (f"{scenario}", bucket(n), f"ego {'visible' if visible else 'invisible'}")
        try:
            obs, _ = env.reset(seed=int(rng.integers(2**31)))
            check_observation(obs, env.observation_space, f"{label} reset")
            done, step, event = False, 0, "running"
            while not done:
                if continuous:
                    v = rng.uniform(-1.5, 1.5, 2) * env.config.ego_v_pref
                    obs, reward, terminated, truncated, info = env.step_velocity(v)
                else:
                    obs, reward, terminated, truncated, info = env.step(int(env.action_space.sample()))
                step += 1
                where = f"{label} step {step}"
                check_observation(obs, env.observation_space, where)
                if not math.isfinite(reward):
                    raise FloatingPointError(f"{where}: non-finite reward {reward}")
                depth = max_overlap(env.human_positions, env.world.radii[1:])
                for tally in (total, *(groups.setdefault(k, Tally()) for k in keys)):
                    tally.add_step(depth, where)
                done = terminated or truncated
                event = info["event"]
        except Exception:  # noqa: BLE001 - the soak reports every failure instead of stopping at the first
            failures.append(f"{label}:\n{traceback.format_exc()}")
            event = "failed"
        for tally in (total, *(groups.setdefault(k, Tally()) for k in keys)):
            tally.merge_episode(event)
        if progress_every and (episode + 1) % progress_every == 0:
            elapsed = time.perf_counter() - t0
            print(f"  {episode + 1} episodes, {elapsed:.0f} s, {(episode + 1) / elapsed:.1f} episodes/s",
                  file=sys.stderr, flush=True)
    seconds = time.perf_counter() - t0
    return {"episodes": episodes, "seed": seed, "seconds": seconds, "episodes_per_s": episodes / seconds,
            "steps_per_s": total.steps / seconds, "failures": failures, "total": total.row(),
            "groups": {k: v.row() for k, v in groups.items()}}


def print_report(report: dict) -> None:
    t = report["total"]
    print(f"soak: {report['episodes']} episodes, {t['steps']} steps in {report['seconds']:.1f} s "
          f"({report['episodes_per_s']:.1f} episodes/s, {report['steps_per_s']:.0f} steps/s), "
          f"{len(report['failures'])} failed")
    print(f"outcomes: {t['events']}")
    print("\n| group | episodes | steps | steps with a human-human overlap | worst overlap (m) |")
    print("|---|---|---|---|---|")
    for name, row in [("all", t), *report["groups"].items()]:
        print(f"| {name} | {row['episodes']} | {row['steps']} | {100 * row['overlap_step_fraction']:.3f} % | "
              f"{row['worst_overlap_m']:.4f} |")
    if t["worst_overlap_m"] > 0:
        print(f"\nworst overlap {t['worst_overlap_m']:.4f} m at {t['worst_at']}")
    for failure in report["failures"][:5]:
        print(f"\nFAILED {failure}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the report as JSON to this path")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    report = run(args.episodes, args.seed)
    print_report(report)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(report, handle, indent=2)
    return 1 if report["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
