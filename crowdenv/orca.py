"""Optimal Reciprocal Collision Avoidance, as RVO2 2.0.x computes it, for whole scenes at once.

Why our own port: the humans of the crowd environment walk by ORCA (as in CrowdNav, which uses
the Python-RVO2 bindings), but the environment needs many small independent scenes per step
(one per candidate ego action), which a per-simulator C++ binding cannot batch. The per-agent
logic is a faithful port of RVO2's ``Agent::computeNeighbors`` / ``computeNewVelocity`` /
``linearProgram1/2/3`` into compiled numba kernels (:mod:`crowdenv._orca_kernels`); this module
validates inputs and converts them to the fixed dtypes the kernels are compiled for.

Differences from RVO2:
- float64 arithmetic instead of float32. Where the LP is feasible, velocities agree with RVO2
  2.0.3 to about 1e-4 (checked one-off against the C++ library on thousands of random scenes
  with agents, boxes, segments and non-convex polygons). Where RVO2 falls back to linearProgram3,
  or where obstacle half-planes meet in a single point (an agent touching or inside an obstacle),
  float32 rounding decides discrete branches, so a few such agents get a different answer;
- agents at exactly equal distance are ordered by index (RVO2's order there follows its agent
  k-d tree); this can only change the answer in the infeasible (linearProgram3) case. Obstacles
  are split and visited with RVO2's own obstacle k-d tree, so their order matches;
- where RVO2 divides by zero (coincident agents with equal velocities, a zero-radius agent
  exactly on an obstacle vertex) we return a finite, symmetric answer instead of NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from crowdenv import _orca_kernels as _k

__all__ = [
    "OrcaParams",
    "ObstacleSet",
    "OrcaLines",
    "prepare_obstacles",
    "orca_velocities",
    "orca_velocities_batched",
    "orca_lines",
]


@dataclass(frozen=True)
class OrcaParams:
    """RVO2 simulator parameters shared by all agents (seconds, meters)."""

    time_step: float = 0.25
    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    time_horizon_obst: float = 5.0

    def __post_init__(self) -> None:
        for name in ("time_step", "neighbor_dist", "time_horizon", "time_horizon_obst"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"OrcaParams.{name} must be a number, got {value!r}")
            if not (math.isfinite(float(value)) and float(value) > 0.0):
                raise ValueError(f"OrcaParams.{name} must be positive and finite, got {value!r}")
        mn = self.max_neighbors
        if isinstance(mn, bool) or not isinstance(mn, (int, np.integer)) or mn < 0:
            raise ValueError(f"OrcaParams.max_neighbors must be an int >= 0, got {mn!r}")


@dataclass(frozen=True)
class ObstacleSet:
    """Static obstacles as RVO2 holds them after ``processObstacles``.

    One entry per vertex (= the edge from it to ``next``), including the vertices RVO2's obstacle
    k-d tree adds where a split line cuts an edge, plus that tree (visited in RVO2's order, so
    obstacle neighbours at equal distance come in the same order). Build it with
    :func:`prepare_obstacles` (cached; read-only arrays, which the kernels are compiled for)
    rather than by hand, and pass it instead of the polygon list in hot loops.
    """

    points: np.ndarray  # (M, 2) float64, vertex positions
    unit_dirs: np.ndarray  # (M, 2) float64, unit vector along the edge starting here
    convex: np.ndarray  # (M,) bool, RVO2's isConvex_
    next: np.ndarray  # (M,) int64, next vertex of the same polygon
    prev: np.ndarray  # (M,) int64, previous vertex
    tree_obstacle: np.ndarray  # (M,) int64, edge held by each k-d tree node (node 0 = root)
    tree_left: np.ndarray  # (M,) int64, left child node or -1
    tree_right: np.ndarray  # (M,) int64, right child node or -1

    @property
    def num_edges(self) -> int:
        return int(self.points.shape[0])


def _frozen(values, dtype) -> np.ndarray:
    """Contiguous read-only copy: prepared sets are cached and shared, so nobody may edit them."""
    arr = np.array(values, dtype=dtype, order="C")
    arr.setflags(write=False)
    return arr


def _empty_obstacles() -> ObstacleSet:
    f = _frozen(np.zeros((0, 2)), np.float64)
    i = _frozen(np.zeros(0), np.int64)
    return ObstacleSet(points=f, unit_dirs=f, convex=_frozen(np.zeros(0), np.bool_), next=i, prev=i,
                       tree_obstacle=i, tree_left=i, tree_right=i)


_EMPTY_OBSTACLES = _empty_obstacles()


def _left_of(a, b, c) -> float:
    """RVO2's leftOf: > 0 when c is left of the directed line a -> b."""
    return (a[0] - c[0]) * (b[1] - a[1]) - (a[1] - c[1]) * (b[0] - a[0])


def _balance(left: int, right: int) -> tuple[int, int]:
    """RVO2's split quality: (larger side, smaller side), compared lexicographically."""
    return max(left, right), min(left, right)


class _ObstacleTreeBuilder:
    """RVO2's KdTree::buildObstacleTree: choose split edges, cutting edges that cross them.

    Not a hot path (runs once per obstacle set), so plain Python on lists.
    """

    def __init__(self, points, dirs, convex, nxt, prv) -> None:
        self.points, self.dirs, self.convex, self.next, self.prev = points, dirs, convex, nxt, prv
        self.node_obstacle: list[int] = []
        self.node_left: list[int] = []
        self.node_right: list[int] = []

    def _side(self, i: int, j: int) -> tuple[float, float]:
        a, b = self.points[i], self.points[self.next[i]]
        return _left_of(a, b, self.points[j]), _left_of(a, b, self.points[self.next[j]])

    def build(self, edges: list[int]) -> int:
        if not edges:
            return -1
        eps = _k.RVO_EPSILON
        count = len(edges)
        best, min_left, min_right = 0, count, count
        for ii, i in enumerate(edges):
            left = right = 0
            for jj, j in enumerate(edges):
                if ii == jj:
                    continue
                l1, l2 = self._side(i, j)
                if l1 >= -eps and l2 >= -eps:
                    left += 1
                elif l1 <= eps and l2 <= eps:
                    right += 1
                else:
                    left += 1
                    right += 1
                if _balance(left, right) >= _balance(min_left, min_right):
                    break
            if _balance(left, right) < _balance(min_left, min_right):
                best, min_left, min_right = ii, left, right
        i = edges[best]
        left_edges: list[int] = []
        right_edges: list[int] = []
        for jj, j in enumerate(edges):
            if jj == best:
                continue
            l1, l2 = self._side(i, j)
            if l1 >= -eps and l2 >= -eps:
                left_edges.append(j)
            elif l1 <= eps and l2 <= eps:
                right_edges.append(j)
            else:
                # Split edge j where it crosses the line of edge i.
                a, b = self.points[i], self.points[self.next[i]]
                j1, j2 = self.points[j], self.points[self.next[j]]
                ab = b - a
                t = ((ab[0] * (j1[1] - a[1]) - ab[1] * (j1[0] - a[0]))
                     / (ab[0] * (j1[1] - j2[1]) - ab[1] * (j1[0] - j2[0])))
                new = len(self.points)
                j2_index = self.next[j]
                self.points.append(j1 + t * (j2 - j1))
                self.dirs.append(self.dirs[j].copy())
                self.convex.append(True)
                self.prev.append(j)
                self.next.append(j2_index)
                self.next[j] = new
                self.prev[j2_index] = new
                if l1 > 0.0:
                    left_edges.append(j)
                    right_edges.append(new)
                else:
                    right_edges.append(j)
                    left_edges.append(new)
        node = len(self.node_obstacle)
        self.node_obstacle.append(i)
        self.node_left.append(-1)
        self.node_right.append(-1)
        self.node_left[node] = self.build(left_edges)
        self.node_right[node] = self.build(right_edges)
        return node


def prepare_obstacles(obstacles: Sequence[np.ndarray] | ObstacleSet | None) -> ObstacleSet:
    """Convert polygons to RVO2's obstacle representation (``addObstacle`` + ``processObstacles``).

    Each polygon is a (K, 2) array, K >= 2, counter-clockwise for a solid obstacle (clockwise
    encloses the agents, as in RVO2); a 2-vertex polygon is a two-sided wall segment.
    """
    if obstacles is None:
        return _EMPTY_OBSTACLES
    if isinstance(obstacles, ObstacleSet):
        return obstacles
    if isinstance(obstacles, np.ndarray) and obstacles.ndim == 2:
        raise ValueError("obstacles must be a list of (K, 2) polygons, not a single array; wrap it in a list")
    arrays = [np.asarray(poly, dtype=np.float64) for poly in obstacles]
    # Building the k-d tree costs ~1 ms, so callers that pass the same polygons every step (the
    # environment's walls) hit this small cache, keyed on the exact coordinates.
    key = tuple((a.shape, a.tobytes()) for a in arrays)
    cached = _PREPARED.get(key)
    if cached is not None:
        return cached
    prepared = _build_obstacles(arrays)
    if len(_PREPARED) >= _PREPARED_MAX:
        _PREPARED.pop(next(iter(_PREPARED)))
    _PREPARED[key] = prepared
    return prepared


_PREPARED: dict[tuple, ObstacleSet] = {}
_PREPARED_MAX = 64


def _build_obstacles(arrays: list[np.ndarray]) -> ObstacleSet:
    """Validate polygons, link their vertices as addObstacle does, then build the k-d tree."""
    points: list[np.ndarray] = []
    dirs: list[np.ndarray] = []
    convex: list[bool] = []
    nxt: list[int] = []
    prv: list[int] = []
    for idx, arr in enumerate(arrays):
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
            raise ValueError(f"obstacles[{idx}] must have shape (K, 2) with K >= 2, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"obstacles[{idx}] contains non-finite coordinates")
        k = arr.shape[0]
        offset = len(points)
        for v in range(k):
            this, after = arr[v], arr[(v + 1) % k]
            edge = after - this
            length = float(np.hypot(edge[0], edge[1]))
            if length <= 0.0:
                raise ValueError(f"obstacles[{idx}] has coincident consecutive vertices at index {v}")
            points.append(this.copy())
            dirs.append(edge / length)
            # A segment's two ends are convex; otherwise RVO2's leftOf(prev, this, next) >= 0.
            convex.append(True if k == 2 else _left_of(arr[v - 1], this, after) >= 0.0)
            nxt.append(offset + (v + 1) % k)
            prv.append(offset + (v - 1) % k)
    if not points:
        return _EMPTY_OBSTACLES
    builder = _ObstacleTreeBuilder(points, dirs, convex, nxt, prv)
    builder.build(list(range(len(points))))
    return ObstacleSet(
        points=_frozen(np.array(builder.points).reshape(-1, 2), np.float64),
        unit_dirs=_frozen(np.array(builder.dirs).reshape(-1, 2), np.float64),
        convex=_frozen(builder.convex, np.bool_),
        next=_frozen(builder.next, np.int64),
        prev=_frozen(builder.prev, np.int64),
        tree_obstacle=_frozen(builder.node_obstacle, np.int64),
        tree_left=_frozen(builder.node_left, np.int64),
        tree_right=_frozen(builder.node_right, np.int64),
    )


@dataclass(frozen=True)
class OrcaLines:
    """Each agent's ORCA half-planes (RVO2 ``orcaLines_``), for checking constraints.

    Line k of agent i is permitted where ``det(directions[i,k], points[i,k] - v) <= 0``, i.e.
    to the left of the directed line. Obstacle lines come first (``num_obstacle_lines``).
    """

    points: np.ndarray  # (N, L, 2); rows >= counts[i] are unused
    directions: np.ndarray  # (N, L, 2)
    counts: np.ndarray  # (N,) int64
    num_obstacle_lines: np.ndarray  # (N,) int64
    lp2_feasible: np.ndarray  # (N,) bool: False where RVO2 fell back to linearProgram3
    velocities: np.ndarray  # (N, 2): the new velocities (same as orca_velocities)


_MESSAGES = {
    _k.BAD_POSITION: "positions must be finite",
    _k.BAD_VELOCITY: "velocities must be finite",
    _k.BAD_PREF_VELOCITY: "pref_velocities must be finite",
    _k.BAD_RADIUS: "radii must be finite and >= 0",
    _k.BAD_MAX_SPEED: "max_speeds must be finite and >= 0",
}


def _as_f64(name: str, value, shape: tuple[int, ...], expected: str) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {expected}, got {arr.shape}")
    return arr


def _obstacle_args(obs: ObstacleSet) -> tuple[np.ndarray, ...]:
    return (obs.points, obs.unit_dirs, obs.convex, obs.next, obs.prev, obs.tree_obstacle, obs.tree_left,
            obs.tree_right)


def _params(params: OrcaParams) -> tuple[float, float, int, float, float]:
    if not isinstance(params, OrcaParams):
        raise ValueError(f"params must be an OrcaParams, got {type(params).__name__}")
    return (float(params.time_step), float(params.neighbor_dist), int(params.max_neighbors),
            float(params.time_horizon), float(params.time_horizon_obst))


def _scene_inputs(positions, velocities, pref_velocities, radii, max_speeds):
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"positions must have shape (N, 2), got {pos.shape}")
    n = pos.shape[0]
    vel = _as_f64("velocities", velocities, (n, 2), f"(N, 2) = ({n}, 2)")
    pref = _as_f64("pref_velocities", pref_velocities, (n, 2), f"(N, 2) = ({n}, 2)")
    rad = _as_f64("radii", radii, (n,), f"(N,) = ({n},)")
    vmax = _as_f64("max_speeds", max_speeds, (n,), f"(N,) = ({n},)")
    return pos, vel, pref, rad, vmax


def orca_velocities(positions, velocities, pref_velocities, radii, max_speeds, params: OrcaParams,
                    obstacles: Sequence[np.ndarray] | ObstacleSet | None = None) -> np.ndarray:
    """New velocities (N, 2) that one RVO2 ``doStep`` would give these agents.

    positions, velocities, pref_velocities: (N, 2); radii, max_speeds: (N,); obstacles: list of
    (K, 2) polygons (see :func:`prepare_obstacles`) or a prepared :class:`ObstacleSet`.
    """
    pos, vel, pref, rad, vmax = _scene_inputs(positions, velocities, pref_velocities, radii, max_speeds)
    dt, nd, mn, th, tho = _params(params)
    obs = prepare_obstacles(obstacles)
    out = np.empty_like(pos)
    active = np.ones(pos.shape[0], dtype=np.bool_)
    code = _k.solve_scene(pos, vel, pref, rad, vmax, active, *_obstacle_args(obs), dt, nd, mn, th, tho, out)
    if code != _k.OK:
        raise ValueError(_MESSAGES[code])
    return out


def orca_velocities_batched(positions, velocities, pref_velocities, radii, max_speeds, params: OrcaParams,
                            obstacles: Sequence[np.ndarray] | ObstacleSet | None = None,
                            active=None, *, parallel: bool = False) -> np.ndarray:
    """New velocities (B, N, 2) for B independent scenes sharing the same static obstacles.

    positions, velocities, pref_velocities: (B, N, 2); radii, max_speeds: (B, N); active: (B, N)
    bool or None (all active). Inactive agents are nobody's neighbour and get velocity 0; their
    inputs are not checked (padding may hold anything, NaN included). ``parallel=True`` spreads
    scenes over numba's threads (about 2x on 2 idle cores for B = 64; off by default because the
    machines are shared and training already runs several processes). Results are identical.
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 2:
        raise ValueError(f"positions must have shape (B, N, 2), got {pos.shape}")
    b, n = pos.shape[:2]
    vel = _as_f64("velocities", velocities, (b, n, 2), f"(B, N, 2) = ({b}, {n}, 2)")
    pref = _as_f64("pref_velocities", pref_velocities, (b, n, 2), f"(B, N, 2) = ({b}, {n}, 2)")
    rad = _as_f64("radii", radii, (b, n), f"(B, N) = ({b}, {n})")
    vmax = _as_f64("max_speeds", max_speeds, (b, n), f"(B, N) = ({b}, {n})")
    if active is None:
        act = np.ones((b, n), dtype=np.bool_)
    else:
        act = np.asarray(active)
        if act.shape != (b, n):
            raise ValueError(f"active must have shape (B, N) = ({b}, {n}), got {act.shape}")
        if act.dtype != np.bool_:
            raise ValueError(f"active must be a bool array, got dtype {act.dtype}")
        act = np.ascontiguousarray(act)
    dt, nd, mn, th, tho = _params(params)
    obs = prepare_obstacles(obstacles)
    out = np.empty_like(pos)
    kernel = _k.solve_batch_parallel if parallel else _k.solve_batch
    code, scene = kernel(pos, vel, pref, rad, vmax, act, *_obstacle_args(obs), dt, nd, mn, th, tho, out)
    if code != _k.OK:
        raise ValueError(f"{_MESSAGES[code]} (scene {scene})")
    return out


def orca_lines(positions, velocities, pref_velocities, radii, max_speeds, params: OrcaParams,
               obstacles: Sequence[np.ndarray] | ObstacleSet | None = None) -> OrcaLines:
    """Every agent's ORCA half-planes plus the LP outcome, for tests and visualisation.

    Not a hot path: it allocates (N, L, 2) arrays, L = obstacle edges + neighbour lines.
    """
    pos, vel, pref, rad, vmax = _scene_inputs(positions, velocities, pref_velocities, radii, max_speeds)
    dt, nd, mn, th, tho = _params(params)
    obs = prepare_obstacles(obstacles)
    n = pos.shape[0]
    n_lines = obs.num_edges + min(mn, max(n - 1, 0)) + 1
    points = np.zeros((n, n_lines, 2))
    directions = np.zeros((n, n_lines, 2))
    counts = np.zeros(n, dtype=np.int64)
    n_obst = np.zeros(n, dtype=np.int64)
    feasible = np.zeros(n, dtype=np.bool_)
    out = np.empty_like(pos)
    active = np.ones(n, dtype=np.bool_)
    code = _k.scene_lines(pos, vel, pref, rad, vmax, active, *_obstacle_args(obs), dt, nd, mn, th, tho,
                          points, directions, counts, n_obst, feasible, out)
    if code != _k.OK:
        raise ValueError(_MESSAGES[code])
    return OrcaLines(points=points, directions=directions, counts=counts, num_obstacle_lines=n_obst,
                     lp2_feasible=feasible, velocities=out)
