"""Trajectory text files (``frame ped x y``): read and validate one, and find the md5-checked ETH/UCY copy.
Both stages read recordings through it, so both see the same validated rows."""
from __future__ import annotations

import hashlib
import logging
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

logger = logging.getLogger(__name__)

ROOT_ENV_VAR = "ETH_UCY_ROOT"
REQUIRED_SUBDIRS: tuple[str, ...] = ("all_data", "train", "val")
# The ETH/UCY copy is package data of predictor, which crowdenv may not import: found as predictor/ beside
# crowdenv/, the layout a clone and an installed wheel share.
SHIPPED_ROOT = Path(__file__).resolve().parent.parent / "predictor" / "datasets" / "eth_ucy"
MD5SUMS_NAME = "MD5SUMS"
# ETH in two versions: Social GAN's files (the literature's) or BIWI's own annotation on its true clock, whose
# files keep the same names one folder down (predictor.data.eth_original writes them)
ETH_VERSIONS = ("sgan", "original")
ORIGINAL_DIR = "eth_original"
_NON_FINITE_WORDS = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}
_COLUMNS = ("frame", "ped", "x", "y")
# ids are read as float64: beyond 2**53 they are no longer exact, so they are refused, not changed
_MAX_ID = 2**53


class DataFileError(ValueError):
    """A trajectory file that cannot be used as it is; the message names the file, row and problem."""


def _check_root(path: Path, source: str) -> Path:
    if not path.is_dir():
        raise FileNotFoundError(f"ETH/UCY data root {str(path)!r} (from {source}) is not a directory")
    missing = [d for d in REQUIRED_SUBDIRS if not (path / d).is_dir()]
    if missing:
        raise FileNotFoundError(
            f"ETH/UCY data root {str(path)!r} (from {source}) lacks the folders {missing}; "
            f"it must contain {list(REQUIRED_SUBDIRS)}")
    return path.resolve()


def _read_md5sums(path: Path) -> dict[str, str]:
    """``MD5SUMS`` as ``md5sum`` writes it: ``<32 hex digits>  <relative path>`` per line."""
    sums: dict[str, str] = {}
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        digest, _, name = line.partition("  ")
        if len(digest) != 32 or not name:
            raise DataFileError(f"{path}: row {number}: expected '<md5>  <file>', got {line!r}")
        sums[name.strip()] = digest.lower()
    return sums


_VERIFIED_ROOTS: set[Path] = set()


def verify_md5sums(root: str | os.PathLike) -> Path:
    """Check every file listed in ``root/MD5SUMS`` (once per process and root); the first missing or
    changed file is named, so a damaged shipped copy is refused before any window is cut from it."""
    root = Path(root).resolve()
    if root in _VERIFIED_ROOTS:
        return root
    sums_file = root / MD5SUMS_NAME
    if not sums_file.is_file():
        raise DataFileError(f"{sums_file}: missing; the shipped ETH/UCY copy cannot be checked")
    for name, expected in _read_md5sums(sums_file).items():
        path = root / name
        if not path.is_file():
            raise DataFileError(f"{path}: missing from the shipped ETH/UCY copy (listed in {sums_file})")
        actual = hashlib.md5(path.read_bytes()).hexdigest()
        if actual != expected:
            raise DataFileError(f"{path}: md5 {actual} differs from {expected} in {sums_file}; "
                                "the shipped ETH/UCY file was changed or damaged (reinstall or git checkout it)")
    _VERIFIED_ROOTS.add(root)
    return root


def resolve_data_root(root: str | os.PathLike | None = None) -> Path:
    """The data folder: ``root`` if given, else ``$ETH_UCY_ROOT``, else the copy shipped inside the
    package (md5-checked), so a clone or an installed wheel runs with nothing beside it."""
    if root not in (None, ""):
        return _check_root(Path(root).expanduser(), "data.root")
    env = os.environ.get(ROOT_ENV_VAR)
    if env:
        return _check_root(Path(env).expanduser(), f"${ROOT_ENV_VAR}")
    return verify_md5sums(_check_root(SHIPPED_ROOT, "the copy shipped with the package"))


_COMMA_HINT = "; the fields look comma-separated, but the format is tab- or whitespace-separated"


def _bad_value_message(text: str, column: str, value: float) -> str:
    if text.strip().lower() in _NON_FINITE_WORDS or math.isinf(value):
        return f"non-finite value {text!r} in column {column!r}"
    return f"non-numeric value {text!r} in column {column!r}" + (_COMMA_HINT if "," in text else "")


def read_trajectory_file(path: str | os.PathLike, frame_step: int | None = None,
                         delimiter: str | None = None, unknown: str | None = None,
                         check_grid: bool = True) -> pd.DataFrame:
    """Read and validate a ``frame ped x y`` file: columns frame, ped (int64), x, y (float64) sorted by
    (frame, ped) and ``row`` (the file's line, for messages); ``attrs`` has ``frame_step`` (the most common
    gap between frame ids), ``frame_origin`` and a ``report``. ``delimiter``: None (whitespace, no header:
    ETH/UCY), ``auto``, ``tab``, ``space``, ``whitespace``, ``comma`` or one character, and then a
    ``frame,ped,x,y`` first line is a header. ``unknown="?"`` (TrajNet test files): a row whose x and y are
    both ``?`` is kept with NaN positions and ``known`` False; every other check still applies to it.
    ``check_grid=False`` (for resampling, which works on times) accepts frame ids on no grid."""
    if unknown not in (None, "?"):
        raise ValueError(f"unknown={unknown!r} must be None or '?'")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark (Windows editors) is not data
    except UnicodeDecodeError as exc:
        raise DataFileError(f"{path}: not a UTF-8 text file ({exc})") from exc
    lines = pd.Series(text.splitlines(), dtype=object)
    sep = _separator(lines, delimiter)
    if unknown is not None and sep == unknown:
        raise ValueError(f"data.delimiter={delimiter!r}: the delimiter cannot be the unknown-position "
                         f"token {unknown!r}")
    if sep is None:
        parts = lines.str.split()
    else:  # explicit separator: fields are stripped, a line of only spaces is blank
        parts = lines.map(lambda line: [f.strip() for f in line.split(sep)] if line.strip() else [])
    header_lines = 0
    if delimiter is not None:
        first = next((k for k in range(len(parts)) if len(parts.iloc[k])), None)
        if first is not None and [f.lower() for f in parts.iloc[first]] == list(_COLUMNS):
            parts.iloc[first] = []  # kept as a blank line so row numbers stay the file's line numbers
            header_lines = 1
    n_fields = parts.str.len().to_numpy() if len(lines) else np.zeros(0, dtype=int)
    blank = n_fields == 0
    wrong = np.flatnonzero(~blank & (n_fields != len(_COLUMNS)))
    if wrong.size:
        i = int(wrong[0])
        hint = _COMMA_HINT if "," in lines.iloc[i] else ""
        raise DataFileError(f"{path}: row {i + 1}: expected {len(_COLUMNS)} columns (frame ped x y), "
                            f"found {int(n_fields[i])}{hint}")
    if blank.all():
        raise DataFileError(f"{path}: empty file (no data rows)")
    rows = np.flatnonzero(~blank) + 1
    table = pd.DataFrame(parts[~blank].tolist(), columns=list(_COLUMNS))
    values = {}
    bad = np.zeros(len(table), dtype=bool)
    unknown_xy = np.zeros(len(table), dtype=bool)
    half_unknown = np.zeros(len(table), dtype=bool)
    if unknown is not None:
        unknown_x, unknown_y = (table[c].to_numpy() == unknown for c in ("x", "y"))
        unknown_xy, half_unknown = unknown_x & unknown_y, unknown_x ^ unknown_y
    for column in _COLUMNS:
        numeric = pd.to_numeric(table[column], errors="coerce").to_numpy(dtype=np.float64)
        values[column] = numeric
        allowed = unknown_xy if column in ("x", "y") else np.zeros(len(table), dtype=bool)
        bad |= ~np.isfinite(numeric) & ~allowed  # '?' coerces to NaN: those positions stay NaN
    bad |= half_unknown
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        if half_unknown[i]:
            which, other = ("x", "y") if table["x"].iloc[i] == unknown else ("y", "x")
            raise DataFileError(f"{path}: row {rows[i]}: {which} is {unknown!r} but {other} is "
                                f"{table[other].iloc[i]!r}; an unknown position needs both x and y "
                                f"{unknown!r}")
        column = next(c for c in _COLUMNS if not np.isfinite(values[c][i]))
        raise DataFileError(f"{path}: row {rows[i]}: "
                            f"{_bad_value_message(table[column].iloc[i], column, values[column][i])}")
    for column in ("frame", "ped"):
        for wrong, problem in ((values[column] != np.round(values[column]), "is not an integer"),
                               (np.abs(values[column]) > _MAX_ID,
                                "is too large (ids must be within +-2**53 to be read exactly)")):
            if wrong.any():
                i = int(np.flatnonzero(wrong)[0])
                raise DataFileError(f"{path}: row {rows[i]}: {column} id {table[column].iloc[i]!r} {problem}")
    frame = values["frame"].astype(np.int64)
    ped = values["ped"].astype(np.int64)
    out_of_order = int(np.count_nonzero(np.diff(frame) < 0))

    df = pd.DataFrame({"frame": frame, "ped": ped, "x": values["x"], "y": values["y"], "row": rows})
    if unknown is not None:
        df["known"] = ~unknown_xy
    df = df.sort_values(["frame", "ped"], kind="mergesort", ignore_index=True)
    repeated = df.duplicated(["frame", "ped"], keep="first").to_numpy()  # stable sort: first = earliest row
    if repeated.any():
        bad_row = df[repeated].sort_values("row").iloc[0]
        key = (int(bad_row["frame"]), int(bad_row["ped"]))
        first_row = int(df["row"][(df["frame"] == key[0]) & (df["ped"] == key[1])].min())
        raise DataFileError(f"{path}: row {int(bad_row['row'])}: duplicate (frame, ped) = {key}, "
                            f"first seen at row {first_row}")

    unique_frames = np.unique(frame)
    inferred: int | None = None
    if unique_frames.size > 1:
        steps, counts = np.unique(np.diff(unique_frames), return_counts=True)
        inferred = int(steps[np.argmax(counts)])  # ties -> the smallest step
    if frame_step is not None and inferred is not None and inferred != frame_step:
        raise DataFileError(f"{path}: inferred frame step {inferred} (most common gap between frame ids) "
                            f"differs from data.frame_step={frame_step}")
    step = frame_step if frame_step is not None else inferred
    origin = int(unique_frames[0])
    phase_changes = 0
    if step is not None and check_grid:
        grid, off = frame_grid(unique_frames, step)
        if off.size:
            bad_frame = int(unique_frames[off[0]])
            starts = np.flatnonzero(np.diff(unique_frames[:off[0]]) % step) + 1  # phases begun before it
            phase_origin = int(unique_frames[starts[-1] if starts.size else 0])
            bad_row = df[df["frame"] == bad_frame].sort_values("row").iloc[0]
            raise DataFileError(
                f"{path}: row {int(bad_row['row'])}: frame id {bad_frame} is off the frame grid "
                f"(grid from frame {phase_origin}, step {step}: ids must be {phase_origin} + k*{step}; "
                f"does the frame step change in this file?)")
        phase_changes = int(np.count_nonzero(np.diff(unique_frames) % step))
        _check_step_constant(path, df, step)
    if phase_changes:
        logger.info("%s: the frame grid changes phase %d time(s) after an empty stretch", path, phase_changes)
    if out_of_order:
        logger.info("%s: %d rows out of frame order; sorted by frame", path, out_of_order)
    df.attrs["frame_step"] = step
    df.attrs["frame_origin"] = origin
    df.attrs["report"] = {"rows": int(len(df)), "blank_lines": int(blank.sum()) - header_lines,
                          "rows_out_of_order": out_of_order, "frame_step": step,
                          "frame_phase_changes": phase_changes}
    if delimiter is not None:
        df.attrs["report"].update({"delimiter": "whitespace" if sep is None else sep,
                                   "header_lines": header_lines})
    if unknown is not None:
        df.attrs["report"]["unknown_rows"] = int(unknown_xy.sum())
    return df


def frame_grid(frames: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Grid index of each sorted distinct frame id, and the positions of ids off the grid.

    Ids ``k * step`` apart are ``k`` grid steps apart. After an empty stretch longer than a step the grid may
    restart at a new phase (BIWI's ETH annotation does, twice): the index then jumps at least 2, so no track is
    joined across the stretch. A gap shorter than a step and not a multiple of it is off the grid."""
    frames = np.asarray(frames, dtype=np.int64)
    gaps = np.diff(frames)
    on_grid = gaps % step == 0
    jump = np.where(on_grid, gaps // step, np.maximum(gaps // step + 1, 2))
    grid = np.concatenate([[0], np.cumsum(jump)]).astype(np.int64)
    off = np.flatnonzero(~on_grid & (gaps < step)) + 1
    return grid, off


def row_grid(frame: np.ndarray, step: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row its grid index (:func:`frame_grid`), with the distinct frames and their indices (to map back)."""
    frames = np.unique(np.asarray(frame, dtype=np.int64))
    grid = frame_grid(frames, step)[0] if step else np.arange(frames.size, dtype=np.int64)
    return grid[np.searchsorted(frames, frame)], frames, grid


DELIMITER_NAMES: dict[str, str | None] = {"tab": None, "space": None, "whitespace": None, "comma": ","}


def _separator(lines: pd.Series, delimiter: str | None) -> str | None:
    """The field separator for ``read_trajectory_file`` (None = runs of whitespace)."""
    if delimiter is None:
        return None
    if delimiter == "auto":
        first = next((line for line in lines if line.strip()), "")
        return "," if "," in first else None
    if delimiter in DELIMITER_NAMES:
        return DELIMITER_NAMES[delimiter]
    if delimiter in ("\t", " "):
        return None
    if len(delimiter) != 1 or delimiter.isalnum() or delimiter in ".-+":
        raise ValueError(f"data.delimiter={delimiter!r} must be auto, tab, space, whitespace, comma or a "
                         f"single separator character")
    return delimiter


def _check_step_constant(path: Path, df: pd.DataFrame, step: int) -> None:
    """Refuse a file whose frame step changes to a multiple of ``step``, which the grid check cannot see:
    a pedestrian in three consecutive distinct frames the same k*step apart (k >= 2), i.e. sampled at a
    coarser step. A real hole (nobody annotated) is a single gap and never looks like that."""
    frames = np.unique(df["frame"].to_numpy())
    if frames.size < 3:
        return
    gap = np.diff(frames) // step  # in grid steps, between consecutive distinct frames
    candidate = np.flatnonzero((gap[:-1] >= 2) & (gap[:-1] == gap[1:]))  # frames[c], [c+1], [c+2]
    if not candidate.size:
        return
    by_frame = df.groupby("frame")["ped"].apply(frozenset)
    for c in candidate:
        a, b, e = (by_frame[frames[c + k]] for k in range(3))
        common = a & b & e
        if common:
            ped = min(common)
            rows = df["row"][(df["frame"] == frames[c + 2]) & (df["ped"] == ped)]
            raise DataFileError(
                f"{path}: row {int(rows.iloc[0])}: the frame step changes: pedestrian {ped} is at frames "
                f"{int(frames[c])}, {int(frames[c + 1])}, {int(frames[c + 2])} ({int(gap[c]) * step} apart, "
                f"no frames between) while the file's frame step is {step}")
