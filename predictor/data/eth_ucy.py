"""ETH/UCY trajectory files -> tracks -> windows of ``obs_len + pred_len`` frames, stride 1, with at least
``min_peds`` tracks (Social GAN's rule). Unlike Social GAN a gap in a pedestrian's frames splits its track
instead of gluing a time jump in; every row left out of a window is counted in ``WindowSet.report``."""
from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import pandas as pd

from attention_rl.artifacts import atomic_write
from crowdenv.recordings import FOLD_TEST_SCENES, RECORDINGS

# the raw-file layer lives in crowdenv; its public names stay importable from here, where stage 2 looks for them
from crowdenv.trajectory_files import (  # noqa: F401
    SHIPPED_ROOT,
    DataFileError,
    read_trajectory_file,
    resolve_data_root,
    verify_md5sums,
)
from crowdenv.trajectory_files import ETH_VERSIONS, ORIGINAL_DIR, row_grid
from predictor.data.eth_original import STEM as ETH_STEM

logger = logging.getLogger(__name__)

# Leave-one-scene-out folds (Social GAN's split): test files from all_data/, train/val from the other scenes
FOLDS: dict[str, dict[str, list[str]]] = {
    fold: {"test": list(scenes), "exclude": list(scenes)} for fold, scenes in FOLD_TEST_SCENES.items()}
# The all-scene model holds no scene out: its "test" is the val/ parts that also picked its checkpoint
# (optimistic; metrics.json says "test_split": "val").
ALL_SCENES = "all"
VALID_FOLDS: tuple[str, ...] = (*FOLDS, ALL_SCENES)
SPLITS: tuple[str, ...] = ("train", "val", "test")
CACHE_FORMAT_VERSION = 1


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass
class DataConfig:
    """Where the data is and how windows are cut (the schema of conf/data/eth_ucy.yaml and synthetic.yaml)."""

    root: str | None = None
    fold: str = "eth"
    obs_len: int = 8
    pred_len: int = 12
    dt: float = 0.4
    frame_step: int | None = None  # None = inferred per file; if set, every file's step must equal it
    min_peds: int = 2
    cache_dir: str | None = ".cache/windows"
    eth_version: str = "sgan"  # sgan (the literature's file) | original (BIWI's annotation, its true clock)

    def __post_init__(self) -> None:
        if self.fold not in VALID_FOLDS:
            raise ValueError(f"data.fold={self.fold!r} is not a fold; valid folds: {list(VALID_FOLDS)}")
        if self.eth_version not in ETH_VERSIONS:
            raise ValueError(f"data.eth_version={self.eth_version!r} is not one of {list(ETH_VERSIONS)}")
        for name in ("obs_len", "pred_len", "min_peds"):
            value = getattr(self, name)
            if not _is_int(value) or value < 1:
                raise ValueError(f"data.{name}={value!r} must be a positive integer")
        if self.obs_len < 2:
            raise ValueError(f"data.obs_len={self.obs_len!r} must be >= 2 (velocities need two frames)")
        if self.frame_step is not None and (not _is_int(self.frame_step) or self.frame_step < 1):
            raise ValueError(f"data.frame_step={self.frame_step!r} must be a positive integer or null")
        if isinstance(self.dt, bool) or not isinstance(self.dt, (int, float)) or not (
                math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"data.dt={self.dt!r} must be a positive number of seconds")

    @property
    def seq_len(self) -> int:
        return self.obs_len + self.pred_len

    def window_key(self) -> dict:
        """The fields that change the windows cut from a file (part of the cache key)."""
        return {"version": CACHE_FORMAT_VERSION, "obs_len": self.obs_len, "pred_len": self.pred_len,
                "min_peds": self.min_peds, "frame_step": self.frame_step}


def scored_split(fold: str, split: str) -> str:
    """The split whose files ``split`` of ``fold`` reads (the all-scene model's "test" is val)."""
    return "val" if fold == ALL_SCENES and split == "test" else split


def split_files(root: str | os.PathLike, fold: str, split: str, eth_version: str = "sgan") -> list[Path]:
    """The files of one split of one fold, in a fixed order; ETH's from ``eth_version``'s annotation."""
    if fold not in VALID_FOLDS:
        raise ValueError(f"data.fold={fold!r} is not a fold; valid folds: {list(VALID_FOLDS)}")
    if split not in SPLITS:
        raise ValueError(f"split={split!r} is not one of {list(SPLITS)}")
    root = Path(root)
    split = scored_split(fold, split)
    if split == "test":
        paths = [root / "all_data" / f"{stem}.txt" for stem in FOLDS[fold]["test"]]
    else:
        exclude = FOLDS[fold]["exclude"] if fold in FOLDS else []
        paths = [root / split / f"{stem}_{split}.txt" for stem in RECORDINGS if stem not in exclude]
    if eth_version not in ETH_VERSIONS:
        raise ValueError(f"data.eth_version={eth_version!r} is not one of {list(ETH_VERSIONS)}")
    if eth_version == "original":  # the same stems and layout, one folder down
        paths = [root / ORIGINAL_DIR / p.relative_to(root) if p.stem.startswith(ETH_STEM) else p for p in paths]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"fold {fold!r} split {split!r}: missing files {missing}")
    return paths


@dataclass
class _FileWindows:
    positions: np.ndarray  # (n, seq_len, 2) float32
    ped_ids: np.ndarray  # (n,) int64
    frame_ids: np.ndarray  # (W,) int64 first frame of each window
    counts: np.ndarray  # (W,) int64 trajectories per window
    report: dict


def _windows_from_table(df: pd.DataFrame, config: DataConfig) -> _FileWindows:
    """Cut windows out of a validated table; vectorised over tracks and window starts."""
    seq_len = config.seq_len
    by_track = df.sort_values(["ped", "frame"], kind="mergesort", ignore_index=True)
    ped = by_track["ped"].to_numpy()
    grid, grid_frames, frame_grid_index = row_grid(by_track["frame"].to_numpy(), df.attrs.get("frame_step"))
    xy = by_track[["x", "y"]].to_numpy(dtype=np.float32)
    same_ped = ped[1:] == ped[:-1]
    gap = same_ped & (np.diff(grid) != 1)
    new_track = np.concatenate([[True], ~same_ped | gap])
    track_first_row = np.flatnonzero(new_track)
    track_len = np.diff(np.append(track_first_row, len(by_track)))
    track_first_grid = grid[track_first_row]
    track_ped = ped[track_first_row]

    n_starts = np.maximum(track_len - seq_len + 1, 0)
    pair_track = np.repeat(np.arange(track_len.size), n_starts)
    within = np.arange(pair_track.size) - np.repeat(np.cumsum(n_starts) - n_starts, n_starts)
    pair_start = track_first_grid[pair_track] + within
    starts, per_start = np.unique(pair_start, return_counts=True)
    kept_starts = starts[per_start >= config.min_peds]
    keep = np.isin(pair_start, kept_starts)
    pair_track, pair_start, within = pair_track[keep], pair_start[keep], within[keep]
    order = np.lexsort((track_ped[pair_track], pair_start))
    pair_track, pair_start, within = pair_track[order], pair_start[order], within[order]
    rows = (track_first_row[pair_track] + within)[:, None] + np.arange(seq_len)
    positions = xy[rows] if rows.size else np.zeros((0, seq_len, 2), dtype=np.float32)
    _, counts = np.unique(pair_start, return_counts=True)

    used_tracks = np.unique(pair_track)
    report = dict(df.attrs.get("report", {}))
    report.update({
        "pedestrians": int(np.unique(ped).size),
        "tracks": int(track_len.size),
        "tracks_split_at_gaps": int(gap.sum()),  # number of gaps = extra tracks created
        "tracks_too_short": int(np.count_nonzero(track_len < seq_len)),
        "rows_in_short_tracks": int(track_len[track_len < seq_len].sum()),
        "tracks_unused_min_peds": int(np.count_nonzero(n_starts > 0) - used_tracks.size),
        "windows_dropped_min_peds": int(np.count_nonzero(per_start < config.min_peds)),
        "windows": int(kept_starts.size),
        "trajectories": int(pair_track.size),
    })
    return _FileWindows(positions=np.ascontiguousarray(positions, dtype=np.float32),
                        ped_ids=track_ped[pair_track].astype(np.int64),
                        frame_ids=grid_frames[np.searchsorted(frame_grid_index, kept_starts)].astype(np.int64),
                        counts=counts.astype(np.int64), report=report)


_CACHE_KEYS = ("meta", "positions", "ped_ids", "frame_ids", "counts", "report")


def _cache_path(cache_dir: Path, path: Path, content: bytes, config: DataConfig) -> tuple[Path, str]:
    digest = hashlib.sha256(content)
    digest.update(json.dumps(config.window_key(), sort_keys=True).encode())
    key = digest.hexdigest()
    return cache_dir / f"{path.stem}-{key[:32]}.npz", key


def _load_cached(cache_file: Path, key: str, seq_len: int) -> _FileWindows:
    with np.load(cache_file, allow_pickle=False) as npz:
        missing = [k for k in _CACHE_KEYS if k not in npz.files]
        if missing:
            raise ValueError(f"missing arrays {missing}")
        if str(npz["meta"]) != key:
            raise ValueError("key mismatch")
        out = _FileWindows(positions=npz["positions"], ped_ids=npz["ped_ids"], frame_ids=npz["frame_ids"],
                           counts=npz["counts"], report=json.loads(str(npz["report"])))
    n = out.ped_ids.shape[0]
    if (out.positions.shape != (n, seq_len, 2) or out.positions.dtype != np.float32
            or out.counts.shape != out.frame_ids.shape or int(out.counts.sum()) != n
            or not np.isfinite(out.positions).all()):
        raise ValueError("inconsistent arrays")
    return out


def _save_cached(cache_file: Path, key: str, windows: _FileWindows) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            np.savez(handle, meta=np.array(key), positions=windows.positions, ped_ids=windows.ped_ids,
                     frame_ids=windows.frame_ids, counts=windows.counts,
                     report=np.array(json.dumps(windows.report)))

    # mode: mkstemp makes 0600; the cache is shared like any build output
    atomic_write(cache_file, write, mode=0o644)


def _file_windows(path: Path, config: DataConfig) -> _FileWindows:
    """Windows of one file, from the cache when a valid entry for these contents and config exists."""
    cache_dir = Path(config.cache_dir) if config.cache_dir else None
    cache_state = "disabled"
    if cache_dir is not None:
        content = path.read_bytes()
        cache_file, key = _cache_path(cache_dir, path, content, config)
        if cache_file.exists():
            try:
                windows = _load_cached(cache_file, key, config.seq_len)
                windows.report["cache"] = "hit"
                return windows
            except Exception as exc:  # noqa: BLE001 - any unreadable entry is rebuilt, never trusted
                logger.warning("cache entry %s is unusable (%s); rebuilding it", cache_file, exc)
                cache_state = "rebuilt"
        else:
            cache_state = "miss"
    windows = _windows_from_table(read_trajectory_file(path, config.frame_step), config)
    if cache_dir is not None:
        try:
            _save_cached(cache_file, key, windows)
        except OSError as exc:  # an unwritable cache slows the next load, it does not stop this one
            logger.warning("cannot write cache entry %s (%s)", cache_file, exc)
            cache_state = "unwritable"
    windows.report["cache"] = cache_state
    return windows


@dataclass
class WindowSet:
    """All windows of one split, flattened over pedestrians: window ``w``'s trajectories are
    ``[window_start[w], window_start[w + 1])``, ordered by pedestrian id."""

    positions: np.ndarray  # (N_traj, obs_len + pred_len, 2) float32, meters
    window_index: np.ndarray  # (N_traj,) int64
    window_start: np.ndarray  # (W + 1,) int64
    file_stem: np.ndarray  # (W,) str
    frame_ids: np.ndarray  # (W,) int64, first frame id of each window
    ped_ids: np.ndarray  # (N_traj,) int64
    report: dict = field(default_factory=dict)
    obs_len: int = 8
    pred_len: int = 12
    dt: float = 0.4

    def __post_init__(self) -> None:
        n, w = self.positions.shape[0], self.file_stem.shape[0]
        if self.positions.ndim != 3 or self.positions.shape[1:] != (self.obs_len + self.pred_len, 2):
            raise ValueError(
                f"positions shape {self.positions.shape} != (N, {self.obs_len + self.pred_len}, 2)")
        if (self.window_start.shape != (w + 1,) or self.window_index.shape != (n,)
                or self.ped_ids.shape != (n,) or self.frame_ids.shape != (w,)
                or int(self.window_start[0]) != 0 or int(self.window_start[-1]) != n):
            raise ValueError("inconsistent WindowSet arrays")

    def __len__(self) -> int:
        return int(self.file_stem.shape[0])

    @property
    def n_trajectories(self) -> int:
        return int(self.positions.shape[0])

    @property
    def traj_file_stem(self) -> np.ndarray:
        """(N_traj,) file stem of each trajectory (for per-file metrics)."""
        return self.file_stem[self.window_index]

    def observed(self) -> np.ndarray:
        return self.positions[:, : self.obs_len]

    def future(self) -> np.ndarray:
        return self.positions[:, self.obs_len:]

    def window_trajectories(self, window_ids: Sequence[int] | np.ndarray) -> np.ndarray:
        """Indices of the trajectories of the given windows, in window order (vectorised)."""
        window_ids = np.asarray(window_ids, dtype=np.int64).reshape(-1)
        begin = self.window_start[window_ids]
        lengths = self.window_start[window_ids + 1] - begin
        offsets = np.cumsum(lengths) - lengths
        return np.repeat(begin - offsets, lengths) + np.arange(int(lengths.sum()), dtype=np.int64)

    def subset(self, window_ids: Sequence[int] | np.ndarray) -> "WindowSet":
        """A new WindowSet of the given windows (in the given order), windows renumbered from 0."""
        window_ids = np.asarray(window_ids, dtype=np.int64).reshape(-1)
        if window_ids.size and (window_ids.min() < 0 or window_ids.max() >= len(self)):
            raise IndexError(
                f"window ids must be in [0, {len(self)}), got {window_ids.min()}..{window_ids.max()}")
        idx = self.window_trajectories(window_ids)
        lengths = self.window_start[window_ids + 1] - self.window_start[window_ids]
        return WindowSet(
            positions=self.positions[idx], window_index=np.repeat(np.arange(window_ids.size), lengths),
            window_start=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            file_stem=self.file_stem[window_ids], frame_ids=self.frame_ids[window_ids],
            ped_ids=self.ped_ids[idx], report={**self.report, "subset_of_windows": int(window_ids.size)},
            obs_len=self.obs_len, pred_len=self.pred_len, dt=self.dt)

    def batches(self, batch_windows: int, shuffle: bool = False,
                rng: np.random.Generator | int | None = None) -> Iterator[np.ndarray]:
        """Trajectory index arrays of ``batch_windows`` whole windows each (a window is never cut,
        so the social terms see every pedestrian of the scene); ``window_index[idx]`` groups them."""
        if not _is_int(batch_windows) or batch_windows < 1:
            raise ValueError(f"batch_windows={batch_windows!r} must be a positive integer")
        order = np.arange(len(self))
        if shuffle:
            order = np.random.default_rng(rng).permutation(order)
        for begin in range(0, order.size, batch_windows):
            yield self.window_trajectories(order[begin: begin + batch_windows])


def _assemble(stems: list[str], parts: list[_FileWindows], config: DataConfig, report: dict) -> WindowSet:
    counts = np.concatenate([p.counts for p in parts]) if parts else np.zeros(0, dtype=np.int64)
    seq_len = config.seq_len
    return WindowSet(
        positions=(np.concatenate([p.positions for p in parts]) if parts
                   else np.zeros((0, seq_len, 2), dtype=np.float32)),
        window_index=np.repeat(np.arange(counts.size, dtype=np.int64), counts),
        window_start=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        file_stem=np.array([s for s, p in zip(stems, parts) for _ in range(p.counts.size)], dtype=str),
        frame_ids=(np.concatenate([p.frame_ids for p in parts]) if parts else np.zeros(0, dtype=np.int64)),
        ped_ids=(np.concatenate([p.ped_ids for p in parts]) if parts else np.zeros(0, dtype=np.int64)),
        report=report, obs_len=config.obs_len, pred_len=config.pred_len, dt=config.dt)


_TOTAL_KEYS = ("rows", "blank_lines", "rows_out_of_order", "pedestrians", "tracks", "tracks_split_at_gaps",
               "tracks_too_short", "rows_in_short_tracks", "tracks_unused_min_peds",
               "windows_dropped_min_peds", "windows", "trajectories")


def load_files(paths: Sequence[str | os.PathLike], config: DataConfig | None = None) -> WindowSet:
    """Windows of arbitrary trajectory files (same format), e.g. to evaluate on your own recordings."""
    config = config or DataConfig()
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("load_files needs at least one file")
    stems = [p.stem for p in paths]
    repeated = sorted({s for s in stems if stems.count(s) > 1})
    if repeated:  # windows and per-file metrics are keyed by file stem
        raise ValueError(f"load_files: file stems must be unique, repeated: {repeated}")
    t0 = time.perf_counter()
    parts, files = [], {}
    for path in paths:
        if not path.is_file():
            raise FileNotFoundError(f"trajectory file {str(path)!r} does not exist")
        part = _file_windows(path, config)
        parts.append(part)
        files[path.stem] = {"path": str(path), **part.report}
    totals = {k: int(sum(f.get(k, 0) for f in files.values())) for k in _TOTAL_KEYS}
    report = {"files": files, "totals": totals,
              "cache_hits": sum(f.get("cache") == "hit" for f in files.values()),
              "load_seconds": round(time.perf_counter() - t0, 4)}
    for stem, info in files.items():
        if info["tracks_split_at_gaps"] or info["rows_out_of_order"]:
            logger.info("%s: %d tracks split at gaps, %d rows sorted into frame order", stem,
                        info["tracks_split_at_gaps"], info["rows_out_of_order"])
    logger.info("loaded %d files: %d windows, %d trajectories (%d tracks too short, %d splits at gaps), "
                "%.2fs", len(files), totals["windows"], totals["trajectories"], totals["tracks_too_short"],
                totals["tracks_split_at_gaps"], report["load_seconds"])
    return _assemble(stems, parts, config, report)


def windows_from_tables(tables: dict[str, pd.DataFrame], config: DataConfig | None = None) -> WindowSet:
    """Windows of tables keyed by file stem, already read and transformed (as :func:`read_trajectory_file`
    returns them), under the window rule and report of :func:`load_files` (no cache)."""
    config = config or DataConfig()
    if not tables:
        raise ValueError("windows_from_tables needs at least one table")
    stems = list(tables)
    parts = [_windows_from_table(tables[stem], config) for stem in stems]
    files = {stem: dict(part.report) for stem, part in zip(stems, parts)}
    totals = {k: int(sum(f.get(k, 0) for f in files.values())) for k in _TOTAL_KEYS}
    return _assemble(stems, parts, config, {"files": files, "totals": totals})


def load_split(config: DataConfig, split: str) -> WindowSet:
    """The train, val or test windows of ``config.fold`` (files as :func:`split_files` lists them)."""
    if split not in SPLITS:
        raise ValueError(f"split={split!r} is not one of {list(SPLITS)}")
    root = resolve_data_root(config.root)
    windows = load_files(split_files(root, config.fold, split, config.eth_version), config)
    windows.report.update({"fold": config.fold, "split": split, "root": str(root), "eth_version": config.eth_version})
    return windows
