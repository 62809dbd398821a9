"""Pair features: the one place where a frame of a scene becomes the scorer's input.

Both the crowd simulator (via ``attention_rl.obs``) and the ETH/UCY pipeline call
:func:`frame_features`, so the scorer sees the same numbers in simulation and on real data.

Conventions (fixed by DESIGN.md, changing them changes the scorer artifact's feature spec):

* Frame of a target i: origin at p_i, x axis along v_i; if |v_i| < ``speed_eps`` the x axis is
  along i's heading when one is given, else along the world x axis. A vector d is expressed
  in that frame as ``(c*dx + s*dy, -s*dx + c*dy)`` with ``(c, s)`` the unit x axis.
* Self features ``[|v_i|, r_i]``; pair features
  ``[px_j, py_j, vx_j, vy_j (target frame), r_j, |p_j - p_i| - r_i - r_j, r_i + r_j]``.
* Local map of neighbour j (CrowdNav's occupancy map): a ``cell_count x cell_count`` grid of
  ``cell_size`` cells centred on j, in j's own frame (same frame rule). A pedestrian k != j at
  local coordinates (x, y) falls into cell ``ix = floor(x / cell_size + cell_count / 2)``
  (same for iy); cells outside ``[0, cell_count)`` are ignored. A point exactly on an inner
  border therefore goes to the *higher* cell, a point on the lower outer border is inside and
  one on the upper outer border is outside. Channels: ``occupancy`` = number of other present
  pedestrians in the cell (a count, not a 0/1 flag), ``mean_vx``/``mean_vy`` = mean velocity of
  those pedestrians expressed in j's frame (0 for empty cells).
* The map is flattened **channel-major**: flat index = ``c * cell_count**2 + iy * cell_count + ix``,
  so ``maps.reshape(..., C, cell_count, cell_count)[..., c, iy, ix]`` is image-like.
* Absent pedestrians contribute nothing (their rows may hold garbage, even NaN); every feature
  of a pair outside ``pair_mask`` is exactly 0.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
import torch
from torch import Tensor

SELF_DIM = 2  # [speed |v_i|, r_i]
PAIR_DIM = 7  # [px_j, py_j, vx_j, vy_j (target frame), r_j, |p_j-p_i|-r_i-r_j, r_i+r_j]
GOAL_DIM = 4  # [distance to goal, velocity along / across the goal direction, v_pref]

KNOWN_CHANNELS = ("occupancy", "mean_vx", "mean_vy")
KNOWN_FRAME_RULES = ("velocity_else_last_heading",)


@dataclass(frozen=True)
class FeatureSpec:
    """Everything that fixes the meaning of the scorer's inputs (stored in the scorer artifact)."""

    cell_count: int = 4
    cell_size: float = 1.0
    channels: tuple[str, ...] = KNOWN_CHANNELS
    default_radius: float = 0.3
    frame_rule: str = "velocity_else_last_heading"
    speed_eps: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "channels", tuple(self.channels))
        if self.cell_count < 1:
            raise ValueError(f"FeatureSpec.cell_count must be >= 1, got {self.cell_count}")
        if not self.cell_size > 0:
            raise ValueError(f"FeatureSpec.cell_size must be > 0, got {self.cell_size}")
        bad = [c for c in self.channels if c not in KNOWN_CHANNELS]
        if bad or len(set(self.channels)) != len(self.channels):
            raise ValueError(f"FeatureSpec.channels {self.channels!r}: each must be one of "
                             f"{KNOWN_CHANNELS}, once")
        if self.frame_rule not in KNOWN_FRAME_RULES:
            raise ValueError(f"FeatureSpec.frame_rule {self.frame_rule!r} not in {KNOWN_FRAME_RULES}")
        if not self.speed_eps >= 0:
            raise ValueError(f"FeatureSpec.speed_eps must be >= 0, got {self.speed_eps}")

    @property
    def map_dim(self) -> int:
        return len(self.channels) * self.cell_count**2

    @property
    def input_dim(self) -> int:
        """Width of one (target, neighbour) row fed to the scorer's first MLP."""
        return SELF_DIM + PAIR_DIM + self.map_dim

    def to_dict(self) -> dict[str, Any]:
        """Plain types only (int, float, str, list) so ``torch.load(weights_only=True)`` accepts it."""
        return {
            "cell_count": int(self.cell_count),
            "cell_size": float(self.cell_size),
            "channels": list(self.channels),
            "default_radius": float(self.default_radius),
            "frame_rule": str(self.frame_rule),
            "speed_eps": float(self.speed_eps),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "FeatureSpec":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        missing = names - set(d)
        if unknown or missing:
            raise ValueError(f"FeatureSpec dict: unknown fields {sorted(unknown)}, "
                             f"missing fields {sorted(missing)}")
        kw = dict(d)
        kw["channels"] = tuple(kw["channels"])
        return cls(**kw)


@dataclass
class Features:
    """Scorer inputs; leading batch dims ``...`` (frames T or batch B), Q targets, P pedestrians."""

    self_feats: Tensor  # (..., Q, SELF_DIM)
    pair_feats: Tensor  # (..., Q, P, PAIR_DIM)
    maps: Tensor  # (..., Q, P, map_dim)
    pair_mask: Tensor  # (..., Q, P) bool
    goal_feats: Tensor | None = field(default=None)  # (..., Q, GOAL_DIM)
    # with ``frame_features(nearest_k=k)``: (..., Q, k') index among the P pedestrians of each pair's
    # neighbour (pair fields are then (..., Q, k'), and maps kept by neighbour (..., 1, P, m) are read
    # through it); None when the pairs are all P pedestrians in order
    neighbours: Tensor | None = field(default=None)

    def apply(self, fn: Callable[[Tensor], Tensor]) -> "Features":
        """Same fields, each passed through ``fn`` (indexing, ``.to(device)``, reshape of batch dims)."""
        return Features(
            fn(self.self_feats),
            fn(self.pair_feats),
            fn(self.maps),
            fn(self.pair_mask),
            None if self.goal_feats is None else fn(self.goal_feats),
            None if self.neighbours is None else fn(self.neighbours),
        )

    def to(self, device: torch.device | str) -> "Features":
        return self.apply(lambda t: t.to(device))

    def __getitem__(self, index: Any) -> "Features":
        """Index the leading batch dim(s), e.g. a replay-memory minibatch."""
        return self.apply(lambda t: t[index])

    def compact(self) -> "Features":
        """Drop neighbour columns masked out for every target of the batch (e.g. the ego itself,
        padding): the scorer's outputs on the kept columns are unchanged, the cost shrinks."""
        if self.neighbours is not None:
            raise ValueError("compact() needs features of all P neighbours (not nearest_k ones)")
        keep = self.pair_mask.reshape(-1, self.pair_mask.shape[-1]).any(dim=0).nonzero().squeeze(-1)
        return Features(self.self_feats, self.pair_feats.index_select(-2, keep),
                        self.maps.index_select(-2, keep), self.pair_mask.index_select(-1, keep),
                        self.goal_feats)

    @property
    def batch_shape(self) -> torch.Size:
        return self.pair_mask.shape[:-2]

    @staticmethod
    def cat(items: Sequence["Features"], dim: int = 0) -> "Features":
        """Concatenate along a leading batch dim (all items need the same P and goal presence)."""
        if not items:
            raise ValueError("Features.cat needs at least one item")
        has_goal = {it.goal_feats is not None for it in items}
        if len(has_goal) != 1:
            raise ValueError("Features.cat: some items have goal_feats and some do not")
        if any(it.neighbours is not None for it in items):
            raise ValueError("Features.cat: nearest_k features (with neighbours) are not concatenated")
        return Features(
            torch.cat([it.self_feats for it in items], dim),
            torch.cat([it.pair_feats for it in items], dim),
            torch.cat([it.maps for it in items], dim),
            torch.cat([it.pair_mask for it in items], dim),
            torch.cat([it.goal_feats for it in items], dim) if has_goal.pop() else None,  # type: ignore[misc]
        )

    def to_dict(self) -> dict[str, Tensor]:
        """Tensors only (for checkpoints loadable with weights_only=True)."""
        d = {"self_feats": self.self_feats, "pair_feats": self.pair_feats, "maps": self.maps,
             "pair_mask": self.pair_mask}
        if self.goal_feats is not None:
            d["goal_feats"] = self.goal_feats
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Tensor]) -> "Features":
        return cls(d["self_feats"], d["pair_feats"], d["maps"], d["pair_mask"], d.get("goal_feats"))


# ----------------------------------------------------------------------------------------------
# helpers


def _as_float(x: Tensor | np.ndarray | Sequence[float], name: str, device: torch.device | None = None
              ) -> Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, Tensor) else x, device=device)
    if t.dtype == torch.bool or t.is_complex():
        raise TypeError(f"{name} must be real numbers, got dtype {t.dtype}")
    return t.to(torch.float32)


def _broadcast(x: Tensor, shape: torch.Size, name: str) -> Tensor:
    try:
        return torch.broadcast_to(x, shape)
    except RuntimeError:
        raise ValueError(f"{name} of shape {tuple(x.shape)} does not fit shape {tuple(shape)}") from None


def _as_bool(x: Tensor | np.ndarray, name: str, device: torch.device | None = None) -> Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, Tensor) else x, device=device)
    if t.is_floating_point():
        return t > 0.5
    return t.to(torch.bool)


def _frame_axes(velocities: Tensor, headings: Tensor | None, speed_eps: float) -> tuple[Tensor, Tensor]:
    """Frame matrix M (..., 2, 2) of each pedestrian (columns: unit x axis u, unit y axis u_perp,
    by the frame rule) and its speed. A row vector d becomes ``d @ M = (d.u, d.u_perp)``."""
    speed = torch.linalg.vector_norm(velocities, dim=-1, keepdim=True)
    moving = speed >= speed_eps
    u = velocities / torch.where(moving, speed, torch.ones_like(speed))
    if headings is None:
        still = torch.tensor([1.0, 0.0], dtype=velocities.dtype, device=velocities.device)
    else:
        h = torch.nan_to_num(headings, nan=0.0)[..., None]
        still = torch.cat((torch.cos(h), torch.sin(h)), dim=-1)
    u = torch.where(moving, u, still)
    perp = u.flip(-1) * torch.tensor([-1.0, 1.0], dtype=u.dtype, device=u.device)
    return torch.stack((u, perp), dim=-1), speed[..., 0]


def frame_axes(velocities: Tensor, headings: Tensor | None, speed_eps: float) -> tuple[Tensor, Tensor]:
    """The frame rule, public: stage 2's ``improved`` recipe puts each pedestrian in the same frame as the
    scorer's pair features (one source of truth). See :func:`_frame_axes`."""
    return _frame_axes(velocities, headings, speed_eps)


def _local_map_sums(pos: Tensor, vel: Tensor, frames: Tensor, present: Tensor, spec: FeatureSpec) -> Tensor:
    """Per-cell sums (..., P_j, 3, n*n) of [count, vx, vy] of the others k around every j, in j's
    frame (channel-major). Split from :func:`maps_from_sums` so a caller that adds one more
    pedestrian to fixed others (the look-ahead ego) can reuse the sums of the others."""
    P = pos.shape[-2]
    n = spec.cell_count
    # rows (p_k - p_j) and v_k for every (j, k), both rotated into j's frame by one matmul per j (2 P_k x 2 rows
    # times j's 2 x 2 frame: far fewer, bigger products than one 2 x 2 product per pair)
    rel = pos[..., None, :, :] - pos[..., :, None, :]
    both = torch.cat((rel, vel[..., None, :, :].expand(rel.shape)), dim=-2) @ frames  # (..., P_j, 2 P_k, 2)
    rel_local, vel_local = both[..., :P, :], both[..., P:, :]
    idx = torch.floor(rel_local / spec.cell_size + n / 2)
    eye = torch.eye(P, dtype=torch.bool, device=pos.device)
    valid = ((idx >= 0) & (idx < n)).all(dim=-1) & present[..., :, None] & present[..., None, :] & ~eye
    cell = idx[..., 1] * n + idx[..., 0]
    cell = torch.where(valid, cell, torch.full_like(cell, n * n)).long()  # n*n = dump bin for ignored points
    validf = valid.to(pos.dtype)[..., None]
    src = torch.cat((validf, vel_local * validf), dim=-1)  # (..., P_j, P_k, 3): count, vx, vy
    sums = torch.zeros((*cell.shape[:-1], n * n + 1, 3), dtype=pos.dtype, device=pos.device)
    sums.scatter_add_(-2, cell[..., None].expand(src.shape), src)
    return sums[..., : n * n, :].transpose(-1, -2)  # (..., P_j, 3, n*n): channel-major


def maps_from_sums(sums: Tensor, spec: FeatureSpec) -> Tensor:
    """[count, vx sum, vy sum] cells (..., 3, n*n) -> the flat map (..., map_dim) of ``spec.channels``
    (occupancy = count, mean velocity = sum / count, 0 in empty cells)."""
    count = sums[..., 0:1, :]
    table = torch.cat((count, sums[..., 1:, :] / count.clamp_min(1.0)), dim=-2)
    wanted = [KNOWN_CHANNELS.index(c) for c in spec.channels]
    if wanted != [0, 1, 2]:
        table = table[..., wanted, :]
    return table.flatten(-2)


def _local_maps(pos: Tensor, vel: Tensor, frames: Tensor, present: Tensor, spec: FeatureSpec) -> Tensor:
    """Occupancy map of every pedestrian j (..., P, map_dim) from the others k, in j's frame."""
    return maps_from_sums(_local_map_sums(pos, vel, frames, present, spec), spec)


# ----------------------------------------------------------------------------------------------
# public API


def goal_features(position: Tensor, velocity: Tensor, goal: Tensor, v_pref: Tensor) -> Tensor:
    """[distance to goal, velocity along the goal direction, velocity across it, v_pref] (..., 4).

    The velocity is expressed in the goal-aligned frame (CrowdNav's self state), not in the target's
    velocity frame: "heading for the goal" is then monotone in these numbers, so the value head
    extrapolates sensibly to look-ahead states that ORCA demonstrations never show (walking away
    from the goal, say). Only the value head sees them; the exported scorer stays goal-free."""
    to_goal = goal - position
    dist = torch.linalg.vector_norm(to_goal, dim=-1, keepdim=True)
    unit = to_goal / dist.clamp_min(1e-9)
    along = (velocity * unit).sum(-1, keepdim=True)
    across = unit[..., 0:1] * velocity[..., 1:2] - unit[..., 1:2] * velocity[..., 0:1]
    return torch.cat((dist, along, across, v_pref[..., None]), dim=-1)


def frame_features(
    positions: Tensor | np.ndarray,
    velocities: Tensor | np.ndarray,
    radii: Tensor | np.ndarray | None,
    present: Tensor | np.ndarray,
    headings: Tensor | np.ndarray | None = None,
    goals: Tensor | np.ndarray | None = None,
    v_pref: Tensor | np.ndarray | None = None,
    targets: Tensor | np.ndarray | Sequence[int] | None = None,
    spec: FeatureSpec = FeatureSpec(),
    maps_by_neighbour: bool = False,
    nearest_k: int | None = None,
) -> Features:
    """Scorer inputs of one frame (or a batch of frames) for targets ``targets`` (default: everyone).

    positions, velocities (..., P, 2); radii (..., P) or None (= ``spec.default_radius``);
    present (..., P) bool; headings (..., P) radians, used only for pedestrians slower than
    ``spec.speed_eps``; goals (..., P, 2) and v_pref (..., P) give goal features (stage 1 only).
    Returns float32 tensors on the device of ``positions``.

    ``maps_by_neighbour``: ``maps`` stays (..., 1, P, map_dim), one map per neighbour j (it does not
    depend on the target), not masked: for :meth:`AttentionScorer.weights_and_logits`, which multiplies
    each map once per neighbour instead of once per pair (masked pairs never count there).

    ``nearest_k``: pairs for each target's k' = min(k, P) nearest present neighbours only
    (:func:`nearest_order` on the distance between the circles), in that order: every per-pair field
    is (..., Q, k') and ``neighbours`` says who each pair's neighbour is. Only the distances are
    computed for all P x P pairs, the features for the kept ones; slots past a target's neighbours
    are masked (their features 0).
    """
    device = positions.device if isinstance(positions, Tensor) else None
    pos = _as_float(positions, "positions", device)
    vel = _as_float(velocities, "velocities", device)
    pres = _as_bool(present, "present", device)
    if pos.ndim < 2 or pos.shape[-1] != 2:
        raise ValueError(f"positions must be (..., P, 2), got shape {tuple(pos.shape)}")
    if vel.shape != pos.shape:
        raise ValueError(f"velocities shape {tuple(vel.shape)} != positions shape {tuple(pos.shape)}")
    if pres.shape != pos.shape[:-1]:
        raise ValueError(f"present shape {tuple(pres.shape)} != positions shape[:-1] {tuple(pos.shape[:-1])}")
    P = pos.shape[-2]
    if radii is None:
        rad = torch.full(pres.shape, spec.default_radius, dtype=pos.dtype, device=pos.device)
    else:
        rad = _broadcast(_as_float(radii, "radii", pos.device), pres.shape, "radii")
    head = None
    if headings is not None:
        head = _broadcast(_as_float(headings, "headings", pos.device), pres.shape, "headings")

    # absent pedestrians may carry garbage: neutralise it so nothing leaks (and no NaN spreads)
    zero = torch.zeros((), dtype=pos.dtype, device=pos.device)
    pos = torch.where(pres[..., None], pos, zero)
    vel = torch.where(pres[..., None], vel, zero)
    rad = torch.where(pres, rad, zero)
    presf = pres.to(pos.dtype)

    frames, speed = _frame_axes(vel, head, spec.speed_eps)  # (..., P, 2, 2), (..., P)

    if targets is None:
        tgt = None
        eye = torch.eye(P, dtype=torch.bool, device=pos.device)
    else:
        tgt = torch.as_tensor(np.asarray(targets) if not isinstance(targets, Tensor) else targets,
                              device=pos.device).long().reshape(-1)
        if tgt.numel() and (int(tgt.min()) < 0 or int(tgt.max()) >= P):
            raise ValueError(f"targets {tgt.tolist()} out of range for P={P} pedestrians")
        eye = tgt[:, None] == torch.arange(P, device=pos.device)[None, :]  # (Q, P)

    # per-pedestrian table [px, py, speed, r, present] -> targets' rows in one selection
    table = torch.cat((pos, speed[..., None], rad[..., None], presf[..., None]), dim=-1)
    if tgt is not None:
        table = table.index_select(table.ndim - 2, tgt)
        frames_i = frames.index_select(frames.ndim - 3, tgt)
    else:
        frames_i = frames
    p_i, sp_i, r_i, pres_i = table[..., 0:2], table[..., 2], table[..., 3], table[..., 4]

    mask = (pres_i[..., :, None] * presf[..., None, :]).bool() & ~eye  # (..., Q, P)
    maskf = mask.to(pos.dtype)[..., None]

    d = pos[..., None, :, :] - p_i[..., :, None, :]  # (..., Q, P, 2)
    r_j = rad[..., None, :].expand(mask.shape)
    r_sum = r_i[..., :, None] + r_j
    dist = torch.linalg.vector_norm(d, dim=-1)
    vel_j = vel[..., None, :, :].expand(d.shape)
    order = None
    if nearest_k is not None:  # keep each target's k nearest: the features below for those pairs only
        order = nearest_order(dist - r_sum, mask, nearest_k)  # (..., Q, k')
        d, vel_j, r_j, r_sum, dist, mask = (gather_neighbours(t, order) for t in (d, vel_j, r_j, r_sum, dist, mask))
        maskf = mask.to(pos.dtype)[..., None]
    K = d.shape[-2]  # both rotated into the target's frame by one (2K x 2) @ (2 x 2) product per target
    local = (torch.cat((d, vel_j), dim=-2) @ frames_i).unflatten(-2, (2, K)).transpose(-3, -2).flatten(-2)
    #       (..., Q, K, 4): px, py, vx, vy
    pair = torch.cat((local, r_j[..., None], (dist - r_sum)[..., None], r_sum[..., None]), dim=-1) * maskf

    maps = _local_maps(pos, vel, frames, pres, spec)[..., None, :, :]  # (..., 1, P, map_dim)
    if not maps_by_neighbour:  # one map per pair (..., Q, P or k', map_dim)
        if order is not None:
            maps = gather_neighbours(maps, order)
        maps = maps * maskf

    self_feats = torch.stack((sp_i, r_i), dim=-1) * pres_i[..., None]

    goal_feats = None
    if goals is not None:
        if v_pref is None:
            raise ValueError("goals given without v_pref: goal features are [dist, v_along, v_across, v_pref]")
        g = _as_float(goals, "goals", pos.device)
        if g.shape != pos.shape:
            raise ValueError(f"goals shape {tuple(g.shape)} != positions shape {tuple(pos.shape)}")
        vp = _broadcast(_as_float(v_pref, "v_pref", pos.device), pres.shape, "v_pref")
        gv = torch.cat((g, vp[..., None]), dim=-1)
        if tgt is not None:
            gv = gv.index_select(gv.ndim - 2, tgt)
        v_i = vel.index_select(vel.ndim - 2, tgt) if tgt is not None else vel
        goal_feats = goal_features(p_i, v_i, gv[..., 0:2], gv[..., 2])
        goal_feats = torch.nan_to_num(goal_feats) * pres_i[..., None]
    elif v_pref is not None:
        raise ValueError("v_pref given without goals")

    return Features(self_feats, pair, maps, mask, goal_feats, order)


def finite_difference_velocities(
    positions: Tensor | np.ndarray, present: Tensor | np.ndarray, dt: float
) -> Tensor:
    """Velocities (x^t - x^(t-1)) / dt from past frames only, (..., T, P, 2).

    Zero at the first frame and wherever frame t or t-1 lacks the pedestrian (no look-ahead,
    so nothing of the future can leak into the features).
    """
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    device = positions.device if isinstance(positions, Tensor) else None
    pos = _as_float(positions, "positions", device)
    pres = _as_bool(present, "present", pos.device)
    if pos.ndim < 3 or pos.shape[-1] != 2 or pres.shape != pos.shape[:-1]:
        raise ValueError(f"positions (..., T, P, 2) and present (..., T, P) expected, got "
                         f"{tuple(pos.shape)} and {tuple(pres.shape)}")
    vel = torch.zeros_like(pos)
    ok = pres[..., 1:, :] & pres[..., :-1, :]
    diff = (pos[..., 1:, :, :] - pos[..., :-1, :, :]) / dt
    vel[..., 1:, :, :] = torch.where(ok[..., None], diff, torch.zeros((), dtype=pos.dtype, device=pos.device))
    return vel


def last_headings(
    velocities: Tensor | np.ndarray,
    present: Tensor | np.ndarray,
    speed_eps: float = FeatureSpec.speed_eps,
    initial: Tensor | np.ndarray | None = None,
) -> Tensor:
    """Heading angle (..., T, P) of the last frame <= t where the pedestrian moved (forward fill).

    Before the first move the heading is ``initial`` (..., P) (default 0 = world x axis); it is
    carried across frames where the pedestrian is absent. Vectorised with a cumulative max over
    frame indices instead of a loop over time.
    """
    device = velocities.device if isinstance(velocities, Tensor) else None
    vel = _as_float(velocities, "velocities", device)
    pres = _as_bool(present, "present", vel.device)
    if vel.ndim < 3 or pres.shape != vel.shape[:-1]:
        raise ValueError(f"velocities (..., T, P, 2) and present (..., T, P) expected, got "
                         f"{tuple(vel.shape)} and {tuple(pres.shape)}")
    T = vel.shape[-3]
    angle = torch.atan2(vel[..., 1], vel[..., 0])
    moving = pres & (torch.linalg.vector_norm(vel, dim=-1) >= speed_eps)
    t_idx = torch.arange(T, device=vel.device).view(T, 1).expand(moving.shape)
    last = torch.where(moving, t_idx, torch.full_like(t_idx, -1)).cummax(dim=-2).values
    filled = torch.gather(angle, -2, last.clamp_min(0))
    if initial is None:
        init = torch.zeros_like(angle)
    else:
        init = torch.broadcast_to(_as_float(initial, "initial", vel.device)[..., None, :], angle.shape)
    return torch.where(last >= 0, filled, init)


def next_headings(velocities: Tensor, previous: Tensor, speed_eps: float = FeatureSpec.speed_eps) -> Tensor:
    """One more frame of :func:`last_headings` for pedestrians present in it: the direction (..., P) of
    ``velocities`` (..., P, 2) where they move (speed >= speed_eps), else ``previous`` carried on. A rollout
    adds frames one at a time; this is the same rule without the cumulative scan over all frames."""
    moving = torch.linalg.vector_norm(velocities, dim=-1) >= speed_eps
    return torch.where(moving, torch.atan2(velocities[..., 1], velocities[..., 0]), previous)


def gather_neighbours(values: Tensor, neighbours: Tensor) -> Tensor:
    """Per-pair values (..., Q, P) or (..., Q, P, m) (or per neighbour, (..., 1, P, m)) at each target's
    listed neighbours ``neighbours`` (..., Q, k) -> (..., Q, k) or (..., Q, k, m)."""
    if values.ndim == neighbours.ndim:
        return torch.gather(values, -1, neighbours)
    values = values.expand(*neighbours.shape[:-1], *values.shape[-2:])  # by neighbour: a view per target
    return torch.gather(values, -2, neighbours[..., None].expand(*neighbours.shape, values.shape[-1]))


def nearest_order(distance: Tensor, mask: Tensor, k: int) -> Tensor:
    """Indices (..., Q, min(k, P)) of each target's k nearest neighbours among ``mask`` (..., Q, P) by
    ``distance`` (..., Q, P), nearest first, ties to the lower index (a stable sort). Slots beyond a
    target's present neighbours point at masked pairs (``mask.gather`` tells which).

    The one rule of "who a target attends to" when attention is limited to its k nearest: stage 1 trains
    the scorer on crowds of a few humans, while an ETH/UCY frame can hold fifty."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"nearest k must be an int >= 1, got {k!r}")
    if distance.shape != mask.shape:
        raise ValueError(f"distance shape {tuple(distance.shape)} != mask shape {tuple(mask.shape)}")
    far = torch.full((), float("inf"), dtype=distance.dtype, device=distance.device)
    keyed = torch.where(mask, distance, far)
    return torch.sort(keyed, dim=-1, stable=True).indices[..., : min(k, mask.shape[-1])]


def check_nearest_k(nearest_k: Any) -> int | None:
    """``scorer.nearest_k``: None (every neighbour) or an int >= 1."""
    if nearest_k is None:
        return None
    if isinstance(nearest_k, bool) or not isinstance(nearest_k, int) or nearest_k < 1:
        raise ValueError(f"scorer.nearest_k must be null (every neighbour) or an int >= 1, got {nearest_k!r}")
    return int(nearest_k)


def attention_inputs(device: torch.device, positions: Any, velocities: Any, present: Any, radii: Any = None,
                     headings: Any = None) -> tuple[Tensor, Tensor | None, Tensor, Tensor | None, Tensor | None, bool]:
    """A scorer's ``attention`` arguments as tensors on ``device``: positions (T, P, 2) float32 (one frame
    (P, 2) becomes T = 1), velocities (T, P, 2), present (T, P), radii and headings (T, P) (a per-pedestrian
    (P,) value holds for every frame; None stays None), and whether a single frame was given. A wrong shape
    is refused naming the argument."""
    pos = torch.as_tensor(np.asarray(positions) if not isinstance(positions, Tensor) else positions,
                          device=device, dtype=torch.float32)
    single = pos.ndim == 2
    if single:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[-1] != 2:
        raise ValueError(f"positions must be (T, P, 2), got {tuple(pos.shape)}")
    T, P = pos.shape[:2]

    def frames(x: Any, name: str, tail: tuple[int, ...]) -> Tensor | None:
        if x is None:
            return None
        t = torch.as_tensor(np.asarray(x) if not isinstance(x, Tensor) else x, device=device)
        if t.ndim == len(tail) + 1:  # one value per pedestrian (or the single frame): all frames
            t = t[None].expand(T, *t.shape)
        if tuple(t.shape) != (T, P, *tail):
            raise ValueError(f"{name} must be {(T, P, *tail)} (T frames, P pedestrians), got {tuple(t.shape)}")
        return t

    return (pos, frames(velocities, "velocities", (2,)), frames(present, "present", ()),
            frames(radii, "radii", ()), frames(headings, "headings", ()), single)
