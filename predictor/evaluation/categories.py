"""TrajNet++'s trajectory categories for every pedestrian of a window set: static, linear, interacting (with its
sub-types leader-follower, collision avoidance, group, other) and non-interacting.

The rules are those of ``get_type`` in the TrajNet++ authors' dataset repository (trajnetplusplusdataset,
``trajnetdataset/get_type.py``), evaluated with their package ``trajnetplusplustools``: its Kalman filter
(``kalman.predict``) and its interaction tests (``interactions.check_interaction``, ``group``,
``get_interaction_type``), not re-derived here. For one primary (each pedestrian of a window in turn; its
neighbours are the others of the window, the people the model sees), the first rule that holds decides:

1. **static**: it moves less than ``static_threshold`` (1 m) from the window's first to its last frame;
2. **linear**: the Kalman filter fitted to its observed frames ends within ``linear_threshold`` (0.5 m) of its
   true last position;
3. **interacting**: a neighbour within ``inter_dist_thresh`` (5 m) lies within ``inter_pos_range`` (15 deg) of
   its heading at some future frame, or it walks in a group (mean distance < 0.8 m, its std < 0.2 m, side by
   side); its sub-types (several may hold) are ``get_interaction_type``'s;
4. **non-interacting**: none of the above.

Like TrajNet++'s they are labels of the ground truth, future frames included: they say which pedestrians a
figure is about and never reach a model. The Kalman fit is slow (about 0.1 s a primary: some 40 minutes for the
five ETH/UCY test sets), so the categories of each file's windows are cached under a key of the windows' own
positions, the rules and the package version; the ETH/UCY test sets' entries ship in
``predictor/datasets/eth_ucy/categories/``. The Kalman filter samples (an average of 5 draws): each primary's
draws are seeded from its position in the file, so a category never changes between runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

TYPES = ("static", "linear", "interacting", "non_interacting")  # TrajNet++'s Types I-IV, in order
SUBTYPES = ("leader_follower", "collision_avoidance", "group", "other")  # get_interaction_type's 1-4
SHIPPED_CACHE = Path(__file__).resolve().parent.parent / "datasets" / "eth_ucy" / "categories"
CACHE_VERSION = 1


@dataclass(frozen=True)
class CategoryRules:
    """get_type's thresholds (TrajNet++'s defaults; conf/stage2.yaml ``eval.categories``)."""

    static_threshold: float = 1.0  # m, first to last frame
    linear_threshold: float = 0.5  # m, Kalman prediction to the true last position
    inter_pos_range: float = 15.0  # deg either side of the heading
    inter_dist_thresh: float = 5.0  # m
    grp_dist_thresh: float = 0.8  # m
    grp_std_thresh: float = 0.2  # m

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"eval.categories.{f.name} must be a number > 0, got {value!r}")


@dataclass
class Categories:
    """Per trajectory (in the WindowSet's order): its type index into :data:`TYPES` and, for interacting ones,
    which of :data:`SUBTYPES` hold."""

    type_index: np.ndarray  # (N,) int8, 0..3
    subtypes: np.ndarray  # (N, 4) bool

    def masks(self) -> dict[str, np.ndarray]:
        """{key: (N,) bool} for every type and ``interacting:<subtype>``: the keys of ``per_type``."""
        out = {name: self.type_index == i for i, name in enumerate(TYPES)}
        for j, name in enumerate(SUBTYPES):
            out[f"interacting:{name}"] = out["interacting"] & self.subtypes[:, j]
        return out


def _primary_category(window: np.ndarray, primary: int, obs_len: int, rules: CategoryRules,
                      seed: tuple[int, ...]) -> tuple[int, list[int]]:
    """get_type for one primary of a window (T, n, 2): (type index 0..3, get_interaction_type's list)."""
    from trajnetplusplustools import interactions, kalman
    from trajnetplusplustools.data import TrackRow

    path = window[:, primary]
    if np.linalg.norm(path[-1] - path[0]) < rules.static_threshold:
        return 0, []
    pred_len = window.shape[0] - obs_len
    rows = [TrackRow(t, 0, float(x), float(y)) for t, (x, y) in enumerate(path)]
    saved = np.random.get_state()  # kalman.predict draws from numpy's global generator
    try:
        np.random.seed(np.random.SeedSequence(seed).generate_state(1)[0])
        prediction, _ = kalman.predict([rows], obs_len, pred_len)[0]
    finally:
        np.random.set_state(saved)
    if np.hypot(prediction[-1].x - path[-1, 0], prediction[-1].y - path[-1, 1]) < rules.linear_threshold:
        return 1, []
    scene = np.concatenate((window[:, primary:primary + 1], np.delete(window, primary, axis=1)), axis=1)
    interacting = np.any(interactions.check_interaction(scene, pos_range=rules.inter_pos_range,
                                                        dist_thresh=rules.inter_dist_thresh, obs_len=obs_len))
    interacting = interacting or np.any(interactions.group(scene, rules.grp_dist_thresh, rules.grp_std_thresh,
                                                           obs_len))
    if not interacting:
        return 3, []
    return 2, interactions.get_interaction_type(scene, rules.inter_pos_range, rules.inter_dist_thresh, obs_len)


def categorise_windows(positions: np.ndarray, window_start: np.ndarray, obs_len: int, rules: CategoryRules,
                       first_row: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(type index (N,), subtypes (N, 4)) of trajectories (N, T, 2) grouped in windows by ``window_start``;
    primary n's Kalman draws are seeded by ``first_row + n`` (its row in its file)."""
    n = positions.shape[0]
    type_index = np.zeros(n, dtype=np.int8)
    subtypes = np.zeros((n, len(SUBTYPES)), dtype=bool)
    for w in range(len(window_start) - 1):
        lo, hi = int(window_start[w]), int(window_start[w + 1])
        window = np.asarray(positions[lo:hi], dtype=np.float64).transpose(1, 0, 2)  # (T, n, 2)
        for p in range(hi - lo):
            t, sub = _primary_category(window, p, obs_len, rules, (CACHE_VERSION, first_row + lo + p))
            type_index[lo + p] = t
            for s in sub:
                subtypes[lo + p, s - 1] = True
    return type_index, subtypes


def _package_version() -> str:
    try:
        return metadata.version("trajnetplusplustools")
    except metadata.PackageNotFoundError as exc:
        raise RuntimeError("eval.per_type needs the package trajnetplusplustools (pip install -e .)") from exc


def _cache_key(positions: np.ndarray, window_start: np.ndarray, obs_len: int, rules: CategoryRules) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(positions, dtype=np.float32).tobytes())
    h.update(np.asarray(window_start, dtype=np.int64).tobytes())
    h.update(json.dumps({"obs_len": obs_len, "rules": dataclasses.asdict(rules), "version": CACHE_VERSION,
                         "trajnetplusplustools": _package_version()}, sort_keys=True).encode())
    return h.hexdigest()


def _chunks(window_start: np.ndarray, parts: int) -> list[tuple[int, int]]:
    """Window ranges [a, b) of about equal numbers of trajectories."""
    n_windows = len(window_start) - 1
    bounds = np.searchsorted(window_start, np.linspace(0, window_start[-1], parts + 1)[1:-1])
    edges = [0, *sorted(set(int(b) for b in bounds if 0 < b < n_windows)), n_windows]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _categorise_chunk(args: tuple[np.ndarray, np.ndarray, int, CategoryRules, int]
                      ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`categorise_windows` of one chunk of a file (a worker process's job)."""
    positions, window_start, obs_len, rules, first_row = args
    return categorise_windows(positions, window_start, obs_len, rules, first_row)


def _entry_name(positions: np.ndarray, window_start: np.ndarray, obs_len: int, rules: CategoryRules,
                stem: str) -> tuple[str, str]:
    key = _cache_key(positions, window_start, obs_len, rules)
    return f"{stem}-{key[:32]}.npz", key


def _file_categories(positions: np.ndarray, window_start: np.ndarray, obs_len: int, rules: CategoryRules,
                     stem: str, cache_dir: Path | None, workers: int) -> tuple[np.ndarray, np.ndarray, str]:
    """One file's windows: from the shipped or the local cache, else computed (``workers`` processes) and cached."""
    name, key = _entry_name(positions, window_start, obs_len, rules, stem)
    for folder in (SHIPPED_CACHE, cache_dir):
        if folder is not None and (folder / name).is_file():
            try:
                with np.load(folder / name, allow_pickle=False) as npz:
                    if str(npz["key"]) == key and npz["type_index"].shape == (positions.shape[0],):
                        return npz["type_index"].astype(np.int8), npz["subtypes"].astype(bool), "hit"
            except (OSError, ValueError, KeyError) as exc:
                log.warning("category cache entry %s is unusable (%s); recomputing it", folder / name, exc)
    log.info("categorising %d trajectories of %s (TrajNet++ rules, %d process(es)); cached afterwards",
             positions.shape[0], stem, workers)
    # each primary's seed is its row in the file, so a split into chunks gives the same draws
    jobs = []
    for a, b in _chunks(window_start, max(1, workers) * 4):
        lo, hi = int(window_start[a]), int(window_start[b])
        jobs.append((positions[lo:hi], window_start[a:b + 1] - lo, obs_len, rules, lo))
    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            parts = list(pool.map(_categorise_chunk, jobs))
    else:
        parts = [_categorise_chunk(j) for j in jobs]
    type_index = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, np.int8)
    subtypes = np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, len(SUBTYPES)), bool)
    if cache_dir is not None:
        try:
            cache_dir.mkdir(parents=True, exist_ok=True)
            tmp = cache_dir / f".{name}.{os.getpid()}.tmp.npz"
            np.savez(tmp, key=np.array(key), type_index=type_index, subtypes=subtypes)
            os.replace(tmp, cache_dir / name)
        except OSError as exc:  # an unwritable cache slows the next evaluation, it does not stop this one
            log.warning("cannot write category cache entry %s (%s)", cache_dir / name, exc)
    return type_index, subtypes, "computed"


def _file_rows(windows: Any) -> list[tuple[str, int, int, np.ndarray]]:
    """(stem, first row, end row, file-local window starts) of each file of a WindowSet."""
    stems = np.asarray(windows.file_stem)
    out = []
    for stem in dict.fromkeys(stems.tolist()):
        ids = np.flatnonzero(stems == stem)
        if np.any(np.diff(ids) != 1):
            raise ValueError(f"the windows of {stem} are not contiguous in this WindowSet")
        lo, hi = int(windows.window_start[ids[0]]), int(windows.window_start[ids[-1] + 1])
        out.append((str(stem), lo, hi, np.asarray(windows.window_start[ids[0]:ids[-1] + 2], dtype=np.int64) - lo))
    return out


def shipped(windows: Any, rules: CategoryRules | None = None) -> dict[str, bool]:
    """Per file of a WindowSet, whether the shipped cache holds its categories (no computing)."""
    rules = rules or CategoryRules()
    return {stem: (SHIPPED_CACHE / _entry_name(np.asarray(windows.positions[lo:hi]), starts, int(windows.obs_len),
                                               rules, stem)[0]).is_file()
            for stem, lo, hi, starts in _file_rows(windows)}


def categorise(windows: Any, rules: CategoryRules | None = None, cache_dir: str | os.PathLike | None = None,
               workers: int = 1) -> tuple[Categories, dict[str, str]]:
    """The categories of every trajectory of a WindowSet, file by file (cached), and per file whether the cache
    had it (``hit``) or it was ``computed``."""
    rules = rules or CategoryRules()
    n = windows.positions.shape[0]
    type_index = np.zeros(n, dtype=np.int8)
    subtypes = np.zeros((n, len(SUBTYPES)), dtype=bool)
    cache = Path(cache_dir) if cache_dir else None
    report: dict[str, str] = {}
    for stem, lo, hi, starts in _file_rows(windows):
        t, s, state = _file_categories(np.asarray(windows.positions[lo:hi]), starts, int(windows.obs_len), rules,
                                       stem, cache, workers)
        type_index[lo:hi], subtypes[lo:hi], report[stem] = t, s, state
    return Categories(type_index, subtypes), report


@dataclass(frozen=True)
class PerTypeSettings:
    """``eval.per_type`` on: the rules, how many processes categorise a file that no cache holds, and the
    local cache (None: none; the shipped entries are always read)."""

    rules: CategoryRules = CategoryRules()
    workers: int = 1
    cache_dir: str | None = ".cache/categories"

    def categorise(self, windows: Any) -> Categories:
        categories, report = categorise(windows, self.rules, self.cache_dir, self.workers)
        log.info("TrajNet++ categories: %s", ", ".join(f"{stem} {state}" for stem, state in report.items()))
        return categories
