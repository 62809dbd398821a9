"""The replay scenario (``crowdenv/Replay-v0``): the ego among recorded pedestrians, denser than CrowdNav's.

Each episode is a clip of one recording; its pedestrians follow it (``mode="replay"``) or walk by ORCA to their
recorded goals (``mode="react"``). The ego crosses the scene as CrowdNav's robot or replaces a pedestrian."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from crowdenv.env import REPLAY_SCENARIO, CrowdEnv, EnvConfig, _pref_velocities
from crowdenv.orca import orca_velocities_batched
from crowdenv.recordings import Recording, load_recording

PARK = np.array([1.0e5, 1.0e5])  # where absent humans wait: far from everyone (and 50 m from each other)
PARK_SPACING = 50.0


class ReplayEnv(CrowdEnv):
    """:class:`CrowdEnv` whose humans come from recordings; ``reset(options={"recording": name, "start": s})``
    fixes the clip. Info adds the clip, its frame (recorded p is at rotate(p - scene_origin, scene_angle)) and
    ``humans_present`` / ``humans_dropped``."""

    _OPTION_KEYS = ("recording", "start")
    REPLAYS = True  # CrowdEnv refuses scenario=replay for itself

    def __init__(self, config: EnvConfig | Mapping | None = None, render_mode: str | None = None, **overrides):
        if config is None or isinstance(config, Mapping):
            overrides = {"scenario": REPLAY_SCENARIO, **overrides}
        super().__init__(config, render_mode, **overrides)
        if self.config.scenario != REPLAY_SCENARIO:
            raise ValueError(f"ReplayEnv needs scenario={REPLAY_SCENARIO!r}, got {self.config.scenario!r}")
        replay = self.config.replay
        self.recordings: list[Recording] = [load_recording(name, replay.data_root, replay.eth_version)
                                             for name in replay.recordings]
        self._clip_steps = self._num_steps_limit + 2  # positions at steps 0..S and one beyond (velocities)
        for rec in self.recordings:
            if not np.isfinite(rec.positions).any():
                raise ValueError(f"replay recording {rec.name} holds no positions")
        self._sched = np.zeros((self._clip_steps, 0, 2))
        self._reacting = np.zeros(0, bool)
        self._gone = np.zeros(0, bool)
        self._present = np.zeros(0, bool)
        self._next: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._clip: tuple[str, float, np.ndarray, float] = ("", 0.0, np.zeros(2), 0.0)
        self._extent = self.config.circle_radius + 1.5
        self._dropped = 0
        self._observed = np.zeros(0, np.int64)  # the humans the observation holds, in its order

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        options = self._seed_and_check(seed, options)
        cfg, replay, rng = self.config, self.config.replay, self.np_random
        names = [r.name for r in self.recordings]
        if "recording" in options and options["recording"] not in names:
            raise ValueError(f"reset option recording={options['recording']!r} is not one of {names}")
        for _ in range(replay.max_episode_draws):
            episode = self._draw_clip(rng, options)
            if episode is not None:
                break
        else:
            raise ValueError(f"no usable replay clip in {replay.max_episode_draws} draws from {names} (ego "
                             f"{replay.ego!r}: min_ego_travel={replay.min_ego_travel} m, min_ego_time="
                             f"{replay.min_ego_time} s, and a start clear of everyone); relax them")
        ego_p, ego_g, sched, self._clip = episode
        n = sched.shape[1]
        self._sched = sched
        present = np.isfinite(sched[0, :, 0])
        positions = np.where(present[:, None], sched[0], self._parked(n))
        velocities = np.where(present[:, None], self._schedule_velocity(0, present), 0.0)
        self.world.set_agents(np.vstack([ego_p[None], positions]), np.vstack([np.zeros((1, 2)), velocities]),
                              np.concatenate([[cfg.ego_radius], np.full(n, cfg.human_radius)]))
        self._ego_goal = ego_g
        d = ego_g - ego_p
        self._ego_theta = math.atan2(d[1], d[0]) % (2.0 * math.pi)
        self._h_goal, self._h_vpref = self._recorded_goals_and_speeds(sched)
        self._h_done = np.zeros(n, bool)
        self._present = present
        self._reacting = present & (replay.mode == "react") & (replay.react_distance is None)
        self._gone = np.zeros(n, bool)
        self._steps, self._next, self._next_human_v = 0, None, None
        self._attention = None
        self._started, self._done = True, False
        extent = max(cfg.circle_radius + 1.5, float(np.nanmax(np.abs(sched[:-1]))) + 0.5 if n else 0.0)
        if self._renderer is not None and abs(extent - self._extent) > 1e-9:
            self._renderer.close()
            self._renderer = None
        self._extent = extent
        obs = self._observation()
        return obs, self._info("running", self._current_separation(), False, None)

    def _draw_clip(self, rng: np.random.Generator, options: dict):
        """(ego start, ego goal, schedule (S + 2, n, 2) in the episode's frame, clip), or None if unfit."""
        cfg, replay = self.config, self.config.replay
        if "recording" in options:
            rec = next(r for r in self.recordings if r.name == options["recording"])
        else:
            weights = np.array([max(r.duration, cfg.time_step) for r in self.recordings])
            rec = self.recordings[int(rng.choice(len(self.recordings), p=weights / weights.sum()))]
        span = (self._clip_steps - 1) * cfg.time_step
        first, last = replay.window(rec.duration)
        latest = max(last - span, first)
        start = float(options["start"]) if "start" in options else float(rng.uniform(first, latest))
        if not first <= start <= last:
            raise ValueError(f"reset option start={start} is outside recording {rec.name}'s replay.span "
                             f"({first:g} to {last:g} s)")
        times = start + cfg.time_step * np.arange(self._clip_steps)
        clip = rec.at(times)  # (S + 2, P, 2)
        clip[times > last + 1e-9] = np.nan  # nobody from beyond the span's end
        in_clip = np.isfinite(clip[:-1, :, 0]).any(axis=0)
        clip = clip[:, in_clip]
        angle = float(rng.uniform(0.0, 2.0 * math.pi)) if replay.rotate else 0.0
        if replay.ego == "pedestrian":
            chosen = self._pedestrian_ego(clip, rng)
            if chosen is None:
                return None
            k, end = chosen
            a, b = clip[0, k], clip[end, k]
            centre = (a + b) / 2.0
            crowd = np.delete(clip, k, axis=1)
            ego_p, ego_g = _turn(a - centre, angle), _turn(b - centre, angle)
            sched = _turn(crowd - centre, angle)
        else:
            now = clip[0][np.isfinite(clip[0, :, 0])]
            centre = now.mean(axis=0) if len(now) else np.nanmean(clip.reshape(-1, 2), axis=0)
            sched = _turn(clip - centre, angle)
            ego_p = np.array([0.0, -cfg.circle_radius])
            ego_g = np.array([0.0, cfg.circle_radius])
        if not self._clear_start(ego_p, sched[0]):
            return None
        return ego_p, ego_g, sched, (rec.name, start, centre, angle)

    def _pedestrian_ego(self, clip: np.ndarray, rng: np.random.Generator) -> tuple[int, int] | None:
        """(column, last step) of a pedestrian fit to be the ego from the clip's start, drawn; else None."""
        replay, dt = self.config.replay, self.config.time_step
        horizon = self._num_steps_limit
        there = np.isfinite(clip[: horizon + 1, :, 0])  # (S + 1, P)
        run = np.cumprod(there, axis=0).sum(axis=0)  # steps present without a gap from step 0
        candidates = []
        for k in np.flatnonzero(run * dt >= replay.min_ego_time):
            end = int(run[k]) - 1
            if np.linalg.norm(clip[end, k] - clip[0, k]) >= replay.min_ego_travel:
                candidates.append((int(k), end))
        if not candidates:
            return None
        return candidates[int(rng.integers(len(candidates)))]

    def _clear_start(self, ego_p: np.ndarray, humans_now: np.ndarray) -> bool:
        cfg = self.config
        here = humans_now[np.isfinite(humans_now[:, 0])]
        if not len(here):
            return True
        gap = np.linalg.norm(here - ego_p, axis=1) - cfg.human_radius - cfg.ego_radius
        return bool(gap.min() > cfg.discomfort_dist)

    def _recorded_goals_and_speeds(self, sched: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each human's last position in the clip (its goal when it reacts) and its mean recorded speed."""
        dt = self.config.time_step
        steps = sched[: self._num_steps_limit + 1]
        there = np.isfinite(steps[:, :, 0])
        last = there.shape[0] - 1 - np.argmax(there[::-1], axis=0)
        n = sched.shape[1]
        goals = steps[last, np.arange(n)]
        moves = np.linalg.norm(np.diff(steps, axis=0), axis=-1)  # NaN where either end is absent
        walked = np.nansum(moves, axis=0)
        time_in = np.maximum(np.isfinite(moves).sum(axis=0), 1) * dt
        return np.nan_to_num(goals), walked / time_in

    def _parked(self, n: int) -> np.ndarray:
        return PARK + PARK_SPACING * np.stack([np.arange(n), np.zeros(n)], axis=1)

    def _schedule_velocity(self, step: int, present: np.ndarray) -> np.ndarray:
        """(n, 2) recorded velocity at ``step``: the backward difference, else the forward one, else 0."""
        dt = self.config.time_step
        here = self._sched[step]
        back = (here - self._sched[step - 1]) / dt if step > 0 else np.full_like(here, np.nan)
        ahead = (self._sched[step + 1] - here) / dt
        v = np.where(np.isfinite(back), back, ahead)
        return np.where(present[:, None] & np.isfinite(v), v, 0.0)

    def _switching(self) -> np.ndarray:
        """Replaying humans that start to react now: the ego has come within react_distance."""
        replay = self.config.replay
        if replay.mode != "react" or replay.react_distance is None:
            return np.zeros_like(self._reacting)
        gap = np.linalg.norm(self.world.positions[1:] - self.world.positions[0], axis=1)
        return self._present & ~self._reacting & (gap < replay.react_distance)

    def _next_humans(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (n, 2) and velocities after the coming step, who is present and who reacts then (cached:
        the look-ahead and the step share it); a reacting human takes one ORCA step to its recorded goal."""
        if self._next is not None:
            return self._next
        cfg, replay, w = self.config, self.config.replay, self.world
        s, n = self._steps, self.num_humans
        reacting = self._reacting | self._switching()
        recorded = self._sched[s + 1]
        replayed = np.isfinite(recorded[:, 0]) & ~reacting & ~self._gone
        appearing_reacts = replay.mode == "react" and replay.react_distance is None
        if appearing_reacts:  # only newcomers follow the recording: for one step, to their recorded start
            replayed &= ~self._present
        positions = np.where(replayed[:, None], recorded, self._parked(n))
        velocities = np.where(replayed[:, None], self._schedule_velocity(s + 1, replayed), 0.0)
        present_next = replayed.copy()
        reacting_next = replayed & appearing_reacts
        walkers = reacting & self._present
        if walkers.any():
            pref = np.zeros((n + 1, 2))
            pref[1:] = _pref_velocities(w.positions[1:], self._h_goal, self._h_vpref)
            max_speeds = np.concatenate([[cfg.ego_v_pref], self._h_vpref])
            active = np.concatenate([[cfg.ego_visible], self._present])
            v = orca_velocities_batched(w.positions[None], w.velocities[None], pref[None],
                                        (w.radii + cfg.orca_radius_margin)[None], max_speeds[None], cfg.orca,
                                        self._obstacles, active=active[None])[0, 1:]
            moved = w.positions[1:] + v * cfg.time_step
            stay = walkers & (np.linalg.norm(moved - self._h_goal, axis=1) >= w.radii[1:])
            positions = np.where(stay[:, None], moved, positions)
            velocities = np.where(stay[:, None], v, velocities)
            present_next |= stay
            reacting_next |= stay
        self._next = (positions, velocities, present_next, reacting_next)
        return self._next

    def _advance(self, ego_v: np.ndarray, theta: float):
        positions, velocities, present_next, reacting_next = self._next_humans()
        reacting_now = self._reacting | self._switching()
        counted = self._present & present_next
        move = np.where(counted[:, None], (positions - self.world.positions[1:]) / self.config.time_step, 0.0)
        out = self._outcomes(ego_v[None], move, counted)
        ego_next = self.world.positions[0] + ego_v * self.config.time_step
        self.world.step(np.vstack([ego_v[None], move]))
        self.world.teleport(np.vstack([ego_next[None], positions]), np.vstack([ego_v[None], velocities]))
        self._ego_theta = theta
        self._steps += 1
        self._gone |= reacting_now & self._present & ~present_next  # arrived at its recorded goal
        self._present, self._reacting = present_next, reacting_next
        self._next, self._next_human_v = None, None
        return self._step_result(out)

    def _info(self, event: str, separation: float, discomfort: bool, who: str | None) -> dict:
        recording, start, origin, angle = self._clip
        return super()._info(event, separation, discomfort, who) | {
            "recording": recording, "clip_start": start, "scene_origin": origin.tolist(), "scene_angle": angle,
            "humans_present": int(self._present.sum()), "humans_dropped": self._dropped}

    def _current_separation(self) -> float:
        if not self._present.any():
            return math.inf
        w = self.world
        d = np.linalg.norm(w.positions[1:] - w.positions[0], axis=1) - w.radii[1:] - w.radii[0]
        return float(d[self._present].min())

    def lookahead(self, actions=None) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """As :meth:`CrowdEnv.lookahead`, the humans' move (recorded or ORCA) computed once for all actions."""
        self._require_started()
        cfg, w = self.config, self.world
        acts = self._check_actions(actions)
        ego_v, theta = self._action_moves(acts)
        positions, velocities, present_next, _ = self._next_humans()
        counted = self._present & present_next
        move = np.where(counted[:, None], (positions - w.positions[1:]) / cfg.time_step, 0.0)
        out = self._outcomes(ego_v, move, counted)
        humans, mask, _, _ = self._pack(positions, velocities, present_next, w.positions[0])
        return self._lookahead_result(out, ego_v, theta, humans, mask)

    def _pack(self, positions: np.ndarray, velocities: np.ndarray, present: np.ndarray, near: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
        """The humans block of those present (the max_humans nearest ``near``), how many were left out, who."""
        m = self.config.max_humans
        index = np.flatnonzero(present)
        dropped = max(len(index) - m, 0)
        if dropped:
            gap = np.linalg.norm(positions[index] - near, axis=1)
            index = np.sort(index[np.argsort(gap, kind="stable")[:m]])
        humans, mask = self._human_rows(positions[index], velocities[index], self.world.radii[1:][index])
        return humans, mask, dropped, index

    def _observation(self) -> dict[str, np.ndarray]:
        cfg, w = self.config, self.world
        ego = self._ego_rows(w.positions[:1], w.velocities[:1], np.array([self._ego_theta]))[0]
        # chosen by the ego's position before the step, as the look-ahead that predicted this observation
        near = w.positions[0] - w.velocities[0] * cfg.time_step if self._steps else w.positions[0]
        humans, mask, self._dropped, self._observed = self._pack(w.positions[1:], w.velocities[1:], self._present,
                                                                 near)
        return {"ego": ego, "humans": humans, "mask": mask}

    def _view_extent(self) -> float:
        return self._extent

    def _drawn_humans(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        w, here = self.world, self._present
        attention = None
        if self._attention is not None:  # the observed humans' weights; the others drawn with 0
            weights = np.zeros(self.num_humans)
            weights[self._observed] = self._attention
            attention = weights[here]
        return w.positions[1:][here], w.radii[1:][here], attention

    def set_attention(self, weights) -> None:
        """Weights of the humans in the last observation (its order), drawn by the next render()."""
        if weights is None:
            self._attention = None
            return
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.shape != (len(self._observed),) or not np.all(np.isfinite(w)):
            raise ValueError(f"attention weights must be {len(self._observed)} finite numbers (the humans of the "
                             f"last observation), got {w.shape}")
        self._attention = w

    def demonstrator_velocity(self) -> np.ndarray:
        """What an ORCA ego (radius + demo_safety_space) would do now among the humans present: (2,)."""
        self._require_started()
        cfg, w = self.config, self.world
        n = self.num_humans
        positions, velocities, _, _ = self._next_humans()
        pref = np.zeros((n + 1, 2))
        pref[0] = _pref_velocities(w.positions[0], self._ego_goal, np.float64(cfg.ego_v_pref))
        pref[1:] = np.where(self._present[:, None], (positions - w.positions[1:]) / cfg.time_step, 0.0)
        radii = w.radii + cfg.orca_radius_margin
        radii[0] += cfg.demo_safety_space
        max_speeds = np.concatenate([[cfg.ego_v_pref], np.maximum(np.linalg.norm(pref[1:], axis=1), 1e-6)])
        active = np.concatenate([[True], self._present])[None]
        v = orca_velocities_batched(w.positions[None], w.velocities[None], pref[None], radii[None],
                                    max_speeds[None], cfg.orca, self._obstacles, active=active)
        return v[0, 0].copy()


def _turn(points: np.ndarray, angle: float) -> np.ndarray:
    """Rotate (..., 2) points about the origin (NaN stays NaN)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.stack([c * points[..., 0] - s * points[..., 1], s * points[..., 0] + c * points[..., 1]], axis=-1)


def make_env(config: EnvConfig, render_mode: str | None = None) -> CrowdEnv:
    """The env of a config: :class:`ReplayEnv` for the replay scenario, else :class:`CrowdEnv`."""
    if config.scenario == REPLAY_SCENARIO:
        return ReplayEnv(replace(config), render_mode)
    return CrowdEnv(replace(config), render_mode)
