"""Speed of the ORCA solver (and, once filled in, of the environment built on it).

Run as ``python -m bench.orca``. Prints microseconds per agent-step for single scenes and for a
batch of 64 scenes, after a warm-up call; JIT compile time is measured separately (in a fresh
process with an empty numba cache, so it is the cost a new checkout pays once).
Floor from the plan: <= 7 us per agent-step at N = 100 (single scene).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from crowdenv.orca import OrcaParams, orca_velocities, orca_velocities_batched

SIZES = (5, 20, 100, 500)
BATCH = 64
FLOOR_US_PER_AGENT_STEP = 7.0


@dataclass(frozen=True)
class Scene:
    positions: np.ndarray
    velocities: np.ndarray
    pref_velocities: np.ndarray
    radii: np.ndarray
    max_speeds: np.ndarray


def crowded_scene(n: int, rng: np.random.Generator, spacing: float = 1.0, radius: float = 0.3) -> Scene:
    """A valid (non-overlapping) but crowded scene: a jittered grid, 1 m apart, random headings.

    Everyone has its full neighbour list within 10 m once n >= ~15, as in a busy crossing.
    """
    side = int(np.ceil(np.sqrt(n)))
    cells = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n].astype(float)
    jitter = (spacing - 2 * radius) / 2 * 0.9
    pos = cells * spacing + rng.uniform(-jitter, jitter, (n, 2))
    heading = rng.uniform(0, 2 * np.pi, n)
    vel = np.c_[np.cos(heading), np.sin(heading)] * rng.uniform(0.5, 1.0, (n, 1))
    goal_dir = rng.uniform(0, 2 * np.pi, n)
    pref = np.c_[np.cos(goal_dir), np.sin(goal_dir)]
    return Scene(pos, vel, pref, np.full(n, radius), np.ones(n))


def _time_call(fn, min_time: float = 0.3, min_reps: int = 5) -> float:
    """Seconds per call: repeat until min_time has passed; the best of 3 such rounds."""
    best = np.inf
    for _ in range(3):
        reps = 0
        t0 = time.perf_counter()
        while True:
            fn()
            reps += 1
            elapsed = time.perf_counter() - t0
            if reps >= min_reps and elapsed >= min_time / 3:
                break
        best = min(best, elapsed / reps)
    return best


def cold_compile_seconds() -> float | None:
    """First-call time in a fresh interpreter with an empty numba cache (= full JIT compile)."""
    code = (
        "import time, numpy as np\n"
        "t = time.perf_counter()\n"
        "from crowdenv.orca import OrcaParams, orca_velocities, orca_velocities_batched\n"
        "p = OrcaParams(); z = np.zeros((2, 2)); z[1] = 1.0\n"
        "orca_velocities(z, z, z, np.full(2, .3), np.ones(2), p, [np.array([[3., 0], [3, 1]])])\n"
        "orca_velocities_batched(z[None], z[None], z[None], np.full((1, 2), .3), np.ones((1, 2)), p)\n"
        "print(time.perf_counter() - t)\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        try:
            out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                 check=True, timeout=600)
        except (subprocess.SubprocessError, OSError):
            return None
    return float(out.stdout.strip().splitlines()[-1])


def bench_orca(sizes=SIZES, batch: int = BATCH, seed: int = 0) -> list[dict]:
    """Microseconds per call and per agent-step, single scene and batched."""
    rng = np.random.default_rng(seed)
    params = OrcaParams()
    rows = []
    for n in sizes:
        s = crowded_scene(n, rng)
        scenes = [crowded_scene(n, rng) for _ in range(batch)]
        bp = np.stack([c.positions for c in scenes])
        bv = np.stack([c.velocities for c in scenes])
        bpref = np.stack([c.pref_velocities for c in scenes])
        br = np.stack([c.radii for c in scenes])
        bm = np.stack([c.max_speeds for c in scenes])

        def single(s=s):
            return orca_velocities(s.positions, s.velocities, s.pref_velocities, s.radii, s.max_speeds,
                                   params)

        def batched(bp=bp, bv=bv, bpref=bpref, br=br, bm=bm):
            return orca_velocities_batched(bp, bv, bpref, br, bm, params)

        single()  # warm-up (compile / cache load excluded from timings)
        batched()
        t_single = _time_call(single)
        t_batch = _time_call(batched)
        rows.append({
            "n": n,
            "single_us_call": t_single * 1e6,
            "single_us_agent": t_single * 1e6 / n,
            "batch_us_call": t_batch * 1e6,
            "batch_us_agent": t_batch * 1e6 / (n * batch),
        })
    return rows


# ---- environment benchmark: the environment helper fills this in ------------------------------
def bench_env(human_num: int = 5, steps: int = 5000, lookahead_reps: int = 500, seed: int = 0) -> dict:
    """Environment steps per second with 5 humans, and the 81-action look-ahead time.

    Steps: random actions, resets included (single process, no wrappers).  Look-ahead: each rep is
    timed on a fresh state (after an untimed step), so it includes the humans' ORCA solve that the
    env caches per state.  Floors from the plan: >= 2,000 steps/s and <= 1 ms.
    """
    from crowdenv.env import CrowdEnv

    env = CrowdEnv(human_num=human_num)
    env.reset(seed=seed)
    env.lookahead()  # load / compile the ORCA kernels outside the timings
    env.step(0)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.integers(env.action_space.n, size=steps).tolist()
    episodes = 0
    t0 = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
            episodes += 1
    steps_per_s = steps / (time.perf_counter() - t0)

    times = []
    env.reset(seed=seed + 1)
    for a in rng.integers(env.action_space.n, size=lookahead_reps).tolist():
        t = time.perf_counter()
        env.lookahead()
        times.append(time.perf_counter() - t)
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    look_ms = np.asarray(times) * 1e3
    result = {"human_num": human_num, "steps_per_s": steps_per_s, "episodes": episodes,
              "lookahead_ms_median": float(np.median(look_ms)),
              "lookahead_ms_p95": float(np.percentile(look_ms, 95))}
    print(f"env, {human_num} humans: {steps_per_s:,.0f} steps/s over {steps} random-action steps "
          f"({episodes} resets); floor >= 2,000: {'OK' if steps_per_s >= 2000 else 'MISSED'}")
    print(f"81-action look-ahead: median {result['lookahead_ms_median']:.3f} ms, p95 "
          f"{result['lookahead_ms_p95']:.3f} ms; floor <= 1 ms: "
          f"{'OK' if result['lookahead_ms_median'] <= 1.0 else 'MISSED'}")
    return result


# ------------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-cold", action="store_true", help="skip the fresh-process JIT compile timing")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    z = np.zeros((1, 2))
    orca_velocities(z, z, z, [0.3], [1.0], OrcaParams())
    orca_velocities_batched(z[None], z[None], z[None], [[0.3]], [[1.0]], OrcaParams())
    warm = time.perf_counter() - t0
    print(f"first call in this process (JIT compile or numba cache load): {warm:.2f} s")
    if not args.no_cold:
        cold = cold_compile_seconds()
        print(f"cold JIT compile (fresh process, empty cache): {cold:.2f} s" if cold is not None
              else "cold JIT compile: could not measure")

    rows = bench_orca()
    print(f"\nORCA, crowded scenes (1 m jittered grid), batch = {BATCH} scenes")
    header = f"{'N':>5} | {'single us/call':>14} | {'single us/agent-step':>20} | " \
             f"{'batch us/call':>13} | {'batch us/agent-step':>19}"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(f"{r['n']:>5} | {r['single_us_call']:>14.1f} | {r['single_us_agent']:>20.2f} | "
              f"{r['batch_us_call']:>13.1f} | {r['batch_us_agent']:>19.2f}")
    at_100 = [r for r in rows if r["n"] == 100]
    if at_100:
        ok = at_100[0]["single_us_agent"] <= FLOOR_US_PER_AGENT_STEP
        print(f"\nfloor <= {FLOOR_US_PER_AGENT_STEP} us/agent-step at N = 100: "
              f"{'OK' if ok else 'MISSED'} ({at_100[0]['single_us_agent']:.2f})")
    print()
    bench_env()


if __name__ == "__main__":
    main()
