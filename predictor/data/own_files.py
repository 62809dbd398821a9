"""Your own recordings -> the tables, windows and scenes that the stage 2 model expects.

A file (``frame ped x y``, or TrajNet++'s ``*.ndjson``) is mapped by an optional homography, then subsampled
(``frame_step``) or resampled inside each track (``resample_dt``, never extrapolated), each step in its report.
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from crowdenv.trajectory_files import _separator, frame_grid, row_grid
from predictor.data.eth_ucy import (
    DataConfig,
    DataFileError,
    WindowSet,
    read_trajectory_file,
    windows_from_tables,
)
from predictor.data.ndjson import NDJSON_SUFFIX, read_ndjson

logger = logging.getLogger(__name__)

COLUMNS = ("frame", "ped", "x", "y")
TIME_TOLERANCE = 1e-9  # in grid steps: a sample this close to a grid time is on it (float time arithmetic)
DENOMINATOR_EPS = 1e-12  # |third homogeneous coordinate| below this: the point maps to infinity


@dataclass
class FilesConfig:
    """Reading and windowing options for your own files (the schema of conf/data/files.yaml)."""

    dir: str | None = None  # folder whose files matching ``patterns`` are evaluated
    patterns: Sequence[str] = ("*.txt", "*.csv", "*.ndjson")
    obs_len: int = 8
    pred_len: int = 12
    dt: float = 0.4  # seconds between the (kept) frames; the models are trained at 0.4
    min_peds: int = 2  # evaluation windows: Social GAN's rule, as on ETH/UCY
    delimiter: str = "auto"  # auto | tab | space | whitespace | comma | one character
    frame_step: int | None = None  # keep frames first + k * frame_step (null = all frames)
    frame_dt: float | str | None = None  # seconds per frame id unit (needed by resample_dt); "1/30" allowed
    resample_dt: float | str | None = None  # resample every track to this step (seconds); "1/30" allowed
    homography: str | None = None  # path of a 3x3 matrix: world = H @ [x, y, 1] / third coordinate

    def __post_init__(self) -> None:
        self.patterns = tuple(self.patterns)
        if not self.patterns or not all(isinstance(p, str) and p for p in self.patterns):
            raise ValueError(f"data.patterns={list(self.patterns)!r} must be a list of glob patterns")
        _separator(pd.Series([], dtype=object), self.delimiter)  # raises on a bad delimiter
        if self.frame_step is not None and (isinstance(self.frame_step, bool)
                                            or not isinstance(self.frame_step, (int, np.integer))
                                            or self.frame_step < 1):
            raise ValueError(f"data.frame_step={self.frame_step!r} must be a positive integer or null")
        for name in ("frame_dt", "resample_dt"):
            value = getattr(self, name)
            if isinstance(value, str):  # "1/30": YAML has no fractions, and 0.0333 is not 1/30
                try:
                    value = float(Fraction(value.strip()))
                except (ValueError, ZeroDivisionError) as exc:
                    raise ValueError(f"data.{name}={value!r} must be a number of seconds or a fraction "
                                     f"such as 1/30") from exc
                setattr(self, name, value)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                      or not (math.isfinite(value) and value > 0)):
                raise ValueError(f"data.{name}={value!r} must be a positive number of seconds or null")
        if self.resample_dt is not None and self.frame_step is not None:
            raise ValueError("data.frame_step and data.resample_dt exclude each other: subsample frames "
                             "(frame_step) or interpolate to a new step (resample_dt), not both")
        if self.resample_dt is not None and self.frame_dt is None:
            raise ValueError("data.resample_dt needs data.frame_dt (seconds per frame id unit, e.g. "
                             "0.0333333 for frame ids counted at 30 fps)")
        self.data_config()  # validates obs_len, pred_len, dt, min_peds
        if self.resample_dt is not None and not math.isclose(self.resample_dt, self.dt, rel_tol=1e-6):
            logger.warning("data.resample_dt=%g s differs from data.dt=%g s, the step the models are trained at",
                           self.resample_dt, self.dt)
        if self.frame_step is not None and self.frame_dt is not None:
            step_dt = self.frame_step * self.frame_dt
            if not math.isclose(step_dt, self.dt, rel_tol=1e-6):
                logger.warning("data.frame_step=%d x data.frame_dt=%g = %g s between kept frames, but the "
                               "windows assume data.dt=%g s", self.frame_step, self.frame_dt, step_dt, self.dt)

    @property
    def step_seconds(self) -> float:
        """Seconds between consecutive frames of the prepared tables (the windows' dt)."""
        return float(self.resample_dt if self.resample_dt is not None else self.dt)

    def data_config(self) -> DataConfig:
        return DataConfig(obs_len=self.obs_len, pred_len=self.pred_len, dt=self.step_seconds,
                          min_peds=self.min_peds, cache_dir=None)


def load_homography(path: str | os.PathLike) -> np.ndarray:
    """A 3x3 matrix from a text file (9 numbers, whitespace or comma separated, as ETH's H.txt)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"data.homography: no matrix file at {str(path)!r}")
    words = path.read_text(encoding="utf-8-sig").replace(",", " ").split()
    try:
        values = np.array([float(w) for w in words], dtype=np.float64)
    except ValueError as exc:
        raise DataFileError(f"{path}: homography must hold 9 numbers: {exc}") from exc
    if values.size != 9 or not np.isfinite(values).all():
        raise DataFileError(f"{path}: homography must hold 9 finite numbers (3x3), found {values.size}")
    matrix = values.reshape(3, 3)
    if abs(np.linalg.det(matrix)) < DENOMINATOR_EPS:
        raise DataFileError(f"{path}: homography is singular (determinant {np.linalg.det(matrix):.3g})")
    return matrix


def apply_homography(xy: np.ndarray, matrix: np.ndarray, source: str = "table") -> np.ndarray:
    """(N, 2) -> (N, 2): ``H @ [x, y, 1]`` divided by its third coordinate (vectorised)."""
    xy = np.asarray(xy, dtype=np.float64)
    world = xy @ matrix[:, :2].T + matrix[:, 2]
    den = world[:, 2]
    bad = np.flatnonzero(np.abs(den) < DENOMINATOR_EPS)
    if bad.size:
        i = int(bad[0])
        raise DataFileError(f"{source}: point {i} ({xy[i, 0]}, {xy[i, 1]}) maps to infinity under the "
                            f"homography (third coordinate {den[i]:.3g})")
    return world[:, :2] / den[:, None]


def validate_dataframe(df: pd.DataFrame, source: str = "DataFrame", check_grid: bool = True) -> pd.DataFrame:
    """A caller's table checked and put in the reader's form; errors name the row and the problem.
    ``check_grid=False`` (resampling works on times) accepts frame ids on no grid."""
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"{source}: expected a pandas DataFrame with columns {list(COLUMNS)}, "
                        f"got {type(df).__name__}")
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise DataFileError(f"{source}: missing columns {missing} (needs {list(COLUMNS)})")
    if df.empty:
        raise DataFileError(f"{source}: no rows")
    values = {c: pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=np.float64) for c in COLUMNS}
    for c in COLUMNS:
        bad = np.flatnonzero(~np.isfinite(values[c]))
        if bad.size:
            raise DataFileError(f"{source}: row {df.index[bad[0]]!r}: column {c!r} holds "
                                f"{df[c].iloc[bad[0]]!r}, not a finite number")
    for c in ("frame", "ped"):
        bad = np.flatnonzero(values[c] != np.round(values[c]))
        if bad.size:
            raise DataFileError(f"{source}: row {df.index[bad[0]]!r}: {c} id {df[c].iloc[bad[0]]!r} "
                                f"is not an integer")
    out = pd.DataFrame({"frame": values["frame"].astype(np.int64), "ped": values["ped"].astype(np.int64),
                        "x": values["x"], "y": values["y"]})
    out = out.sort_values(["frame", "ped"], kind="mergesort", ignore_index=True)
    dup = out.duplicated(["frame", "ped"])
    if dup.any():
        row = out[dup].iloc[0]
        raise DataFileError(f"{source}: duplicate (frame, ped) = ({int(row['frame'])}, {int(row['ped'])})")
    frames = np.unique(out["frame"].to_numpy())
    origin = int(frames[0])
    step = df.attrs.get("frame_step")
    if not (isinstance(step, (int, np.integer)) and step > 0 and not frame_grid(frames, int(step))[1].size):
        step = None
        if frames.size > 1:
            steps, counts = np.unique(np.diff(frames), return_counts=True)
            step = int(steps[np.argmax(counts)])
            off = frame_grid(frames, step)[1]
            if off.size and check_grid:
                raise DataFileError(f"{source}: frame id {int(frames[off[0]])} is off the frame grid (first "
                                    f"frame {origin}, most common step {step})")
    out.attrs = {"frame_step": None if step is None else int(step), "frame_origin": origin,
                 "report": dict(df.attrs.get("report", {"rows": int(len(out))}))}
    return out


def _with_attrs(df: pd.DataFrame, step: int | None, origin: int, report: dict) -> pd.DataFrame:
    df = df.reset_index(drop=True)
    df.attrs = {"frame_step": step, "frame_origin": int(origin), "report": report}
    return df


def subsample(df: pd.DataFrame, frame_step: int, source: str = "table") -> pd.DataFrame:
    """Keep frames ``origin + k * frame_step`` (origin = the table's first frame id)."""
    native = df.attrs.get("frame_step")
    origin = int(df.attrs.get("frame_origin", df["frame"].min()))
    if native is not None and frame_step % native:
        raise DataFileError(f"{source}: data.frame_step={frame_step} is not a multiple of the file's frame step "
                            f"{native} (frame ids between its consecutive frames)")
    if native:  # on the file's grid, phase by phase
        keep = row_grid(df["frame"].to_numpy(), native)[0] % (frame_step // native) == 0
    else:
        keep = ((df["frame"].to_numpy() - origin) % frame_step) == 0
    report = dict(df.attrs.get("report", {}))
    report.update({"frame_step_kept": int(frame_step), "rows_dropped_by_frame_step": int((~keep).sum())})
    return _with_attrs(df.loc[keep, list(COLUMNS)], int(frame_step), origin, report)


def resample(df: pd.DataFrame, frame_dt: float, resample_dt: float, source: str = "table") -> pd.DataFrame:
    """Linear interpolation of every track at times ``t0 + k * resample_dt`` (vectorised over tracks)."""
    native = int(df.attrs.get("frame_step") or 1)
    origin = int(df.attrs.get("frame_origin", df["frame"].min()))
    by = df.sort_values(["ped", "frame"], kind="mergesort", ignore_index=True)
    ped, frame = by["ped"].to_numpy(), by["frame"].to_numpy()
    xy = by[["x", "y"]].to_numpy(dtype=np.float64)
    # a track ends where its next sample is more than 1.5 of the file's usual gap later: times, not a grid
    new_track = np.concatenate([[True], (ped[1:] != ped[:-1]) | (np.diff(frame) > 1.5 * native)])
    first = np.flatnonzero(new_track)
    length = np.diff(np.append(first, len(by)))
    last = first + length - 1
    scale = frame_dt / resample_dt  # grid steps per frame id unit
    u_first = (frame[first] - origin) * scale
    u_last = (frame[last] - origin) * scale
    k_first = np.ceil(u_first - TIME_TOLERANCE).astype(np.int64)
    k_last = np.floor(u_last + TIME_TOLERANCE).astype(np.int64)
    n_k = np.maximum(k_last - k_first + 1, 0)
    track = np.repeat(np.arange(first.size), n_k)
    k = k_first[track] + np.arange(int(n_k.sum())) - np.repeat(np.cumsum(n_k) - n_k, n_k)
    # each grid time between the two samples around it, by their own times (samples need not be evenly spaced):
    # one sorted key, tracks laid end to end, so a single searchsorted serves every track
    u = (frame - origin) * scale
    row_track = np.repeat(np.arange(first.size), length)
    span = float(u.max() - u.min()) + 2.0 if u.size else 2.0
    key = u + row_track * span
    query = k + track * span
    i1 = np.clip(np.searchsorted(key, query - TIME_TOLERANCE), first[track], last[track])
    i0 = np.maximum(i1 - 1, first[track])
    width = key[i1] - key[i0]
    frac = np.where(width > 0, np.clip((query - key[i0]) / np.where(width > 0, width, 1.0), 0.0, 1.0), 0.0)
    pos = xy[i0] * (1.0 - frac)[:, None] + xy[i1] * frac[:, None]
    ratio = resample_dt / frame_dt
    whole = abs(ratio - round(ratio)) < 1e-6 * max(1.0, ratio)
    step = int(round(ratio)) if whole else 1
    new_origin = origin if whole else 0
    out = pd.DataFrame({"frame": new_origin + k * step, "ped": ped[first[track]], "x": pos[:, 0], "y": pos[:, 1]})
    out = out.sort_values(["frame", "ped"], kind="mergesort", ignore_index=True)
    dropped = n_k == 0
    report = dict(df.attrs.get("report", {}))
    report.update({"resample": {"frame_dt": frame_dt, "resample_dt": resample_dt, "rows_in": int(len(by)),
                                "rows_out": int(len(out)), "tracks": int(first.size),
                                "tracks_dropped_no_grid_time": int(dropped.sum()),
                                "rows_in_dropped_tracks": int(length[dropped].sum()),
                                "frame_ids": "original units" if whole else "grid index k"}})
    if dropped.any():
        logger.info("%s: resampling dropped %d tracks (%d rows) that span no %.3g s grid time", source,
                    int(dropped.sum()), int(length[dropped].sum()), resample_dt)
    if not whole:
        logger.info("%s: resample_dt / frame_dt = %g is not a whole number: frame ids are now the grid index k "
                    "(time = t0 + k * %g s)", source, ratio, resample_dt)
    return _with_attrs(out, step, new_origin, report)


def prepare_table(df: pd.DataFrame, config: FilesConfig, source: str = "table",
                  homography: np.ndarray | None = None) -> pd.DataFrame:
    """Homography, then frame_step subsampling or resampling, as the module docstring orders them."""
    df = validate_dataframe(df, source, check_grid=config.resample_dt is None)
    matrix = homography if homography is not None else (
        load_homography(config.homography) if config.homography else None)
    if matrix is not None:
        attrs = df.attrs
        df = df.copy()
        df[["x", "y"]] = apply_homography(df[["x", "y"]].to_numpy(), matrix, source)
        df.attrs = attrs
        df.attrs["report"] = {**attrs.get("report", {}), "homography": str(config.homography or "given")}
    if config.frame_step is not None:
        df = subsample(df, config.frame_step, source)
    elif config.resample_dt is not None:
        df = resample(df, float(config.frame_dt), float(config.resample_dt), source)
    return df


def read_file(path: str | os.PathLike, config: FilesConfig | None = None,
              homography: np.ndarray | None = None) -> pd.DataFrame:
    """One file read (``*.ndjson``: TrajNet++'s format) and prepared (meters, on the ``dt`` grid)."""
    config = config or FilesConfig()
    if Path(path).suffix.lower() == NDJSON_SUFFIX:
        table = validate_dataframe(read_ndjson(path), str(path))
    else:
        table = read_trajectory_file(path, None, config.delimiter, check_grid=config.resample_dt is None)
    return prepare_table(table, config, str(path), homography)


def find_files(directory: str | os.PathLike | None, patterns: Sequence[str]) -> list[Path]:
    """The files of ``directory`` matching ``patterns`` (not recursive), sorted by name."""
    if directory in (None, ""):
        raise ValueError("data.dir is required: the folder of your trajectory files (data.dir=/path/to/dir)")
    root = Path(directory).expanduser()
    if not root.is_dir():
        raise FileNotFoundError(f"data.dir={str(directory)!r} is not a directory")
    paths = sorted({p for pattern in patterns for p in root.glob(pattern) if p.is_file()})
    if not paths:
        raise FileNotFoundError(f"data.dir={str(directory)!r} has no files matching {list(patterns)}")
    stems = [p.stem for p in paths]
    repeated = sorted({s for s in stems if stems.count(s) > 1})
    if repeated:
        raise ValueError(f"data.dir={str(directory)!r}: file stems must be unique (per-file metrics are keyed "
                         f"by them), repeated: {repeated}")
    return paths


def load_dir(config: FilesConfig) -> WindowSet:
    """Evaluation windows of every matching file of ``config.dir`` (report per file, nothing silent)."""
    paths = find_files(config.dir, config.patterns)
    matrix = load_homography(config.homography) if config.homography else None
    tables = {p.stem: read_file(p, config, matrix) for p in paths}
    windows = windows_from_tables(tables, config.data_config())
    for stem, path in zip(tables, paths):
        windows.report["files"][stem]["path"] = str(path)
    totals = windows.report["totals"]
    windows.report["dir"] = str(config.dir)
    logger.info("%s: %d files, %d windows, %d trajectories; %d tracks shorter than %d frames not used, "
                "%d windows with fewer than %d pedestrians dropped", config.dir, len(tables), totals["windows"],
                totals["trajectories"], totals["tracks_too_short"], config.obs_len + config.pred_len,
                totals["windows_dropped_min_peds"], config.min_peds)
    return windows


@dataclass
class Scenes:
    """Observed windows ending at one frame each: the pedestrians present in all ``obs_len`` frames."""

    positions: np.ndarray  # (N, obs_len, 2) float32
    ped_ids: np.ndarray  # (N,) int64
    sizes: np.ndarray  # (S,) pedestrians per scene; scene rows are contiguous, ordered by ped id
    end_frames: np.ndarray  # (S,) last observed frame id of each scene
    report: dict = field(default_factory=dict)

    @property
    def starts(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64)


def observed_scenes(df: pd.DataFrame, obs_len: int, sliding: bool = False) -> Scenes:
    """Scenes ending at the last frame (``sliding``: every frame); the report lists the too-short tracks."""
    step = int(df.attrs.get("frame_step") or 1)
    origin = int(df.attrs.get("frame_origin", df["frame"].min()))
    by = df.sort_values(["ped", "frame"], kind="mergesort", ignore_index=True)
    ped = by["ped"].to_numpy()
    grid = (by["frame"].to_numpy() - origin) // step
    xy = by[["x", "y"]].to_numpy(dtype=np.float32)
    new_track = np.concatenate([[True], (ped[1:] != ped[:-1]) | (np.diff(grid) != 1)])
    first = np.flatnonzero(new_track)
    length = np.diff(np.append(first, len(by)))
    first_grid, last_grid = grid[first], grid[first] + length - 1
    final = int(grid.max())
    if sliding:
        n_end = np.maximum(length - obs_len + 1, 0)
        track = np.repeat(np.arange(first.size), n_end)
        end = first_grid[track] + obs_len - 1 + np.arange(int(n_end.sum())) - np.repeat(np.cumsum(n_end) - n_end,
                                                                                       n_end)
        short = length < obs_len
    else:
        at_end = last_grid == final
        short = at_end & (length < obs_len)
        track = np.flatnonzero(at_end & ~short)
        end = np.full(track.size, final, dtype=np.int64)
    order = np.lexsort((ped[first[track]], end))
    track, end = track[order], end[order]
    rows = (first[track] + (end - first_grid[track]) - (obs_len - 1))[:, None] + np.arange(obs_len)
    ends, sizes = np.unique(end, return_counts=True)
    short_list = [{"ped": int(ped[first[t]]), "first_frame": int(origin + first_grid[t] * step),
                   "last_frame": int(origin + last_grid[t] * step), "frames": int(length[t])}
                  for t in np.flatnonzero(short)]
    report = {"pedestrians": int(np.unique(ped).size), "tracks": int(first.size),
              "scenes": int(ends.size), "predicted": int(track.size), "obs_len": obs_len,
              "mode": "sliding" if sliding else "last frame", "tracks_too_short": len(short_list),
              "too_short": short_list}
    if not sliding:
        report["last_frame"] = int(origin + final * step)
        report["pedestrians_not_at_last_frame"] = int(np.setdiff1d(ped, ped[first[last_grid == final]]).size)
    return Scenes(positions=np.ascontiguousarray(xy[rows] if rows.size else np.zeros((0, obs_len, 2), np.float32)),
                  ped_ids=ped[first[track]].astype(np.int64), sizes=sizes.astype(np.int64),
                  end_frames=(origin + ends * step).astype(np.int64), report=report)
