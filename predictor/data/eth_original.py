"""BIWI's own annotation of the ETH sequence (``obsmat.txt``), on its true clock, cut like Social GAN's files.

Social GAN's ``biwi_eth*.txt`` resample the annotation every 10 frame ids while BIWI labelled every 6th
(0.4 s, 2.5 fps: the dataset's own note and its velocity columns agree), so read at 0.4 s a step their time runs
1.67 times fast. This module turns ``obsmat.txt`` into ``frame ped x y`` files over the same time ranges as Social
GAN's test, train and val files, so either version can stand in for the other::

    python -m predictor.data.eth_original     # rewrite eth_original/ from obsmat.txt and check it
"""
from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np

from crowdenv.trajectory_files import ORIGINAL_DIR, SHIPPED_ROOT, DataFileError
OBSMAT_NAME = "obsmat.txt"
# obsmat.txt's columns (BIWI's README): pos_z and v_z are unused (0); velocities in m/s
OBSMAT_COLUMNS = ("frame", "ped", "x", "z", "y", "vx", "vz", "vy")
STEM = "biwi_eth"
PARTS = {"test": f"all_data/{STEM}.txt", "train": f"train/{STEM}_train.txt", "val": f"val/{STEM}_val.txt"}


def read_obsmat(path: str | Path) -> np.ndarray:
    """(N, 8) float64 rows of ``obsmat.txt``, sorted by (frame, ped); a malformed row is named."""
    path = Path(path)
    rows = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != len(OBSMAT_COLUMNS):
            raise DataFileError(f"{path}: row {number}: expected {len(OBSMAT_COLUMNS)} columns "
                                f"({' '.join(OBSMAT_COLUMNS)}), found {len(fields)}")
        try:
            values = [float(f) for f in fields]
        except ValueError as exc:
            raise DataFileError(f"{path}: row {number}: {exc}") from exc
        if not np.isfinite(values).all() or values[0] != round(values[0]) or values[1] != round(values[1]):
            raise DataFileError(f"{path}: row {number}: frame and ped must be integers and every value finite, "
                                f"got {line.strip()!r}")
        rows.append(values)
    table = np.asarray(rows, dtype=np.float64).reshape(-1, len(OBSMAT_COLUMNS))
    return table[np.lexsort((table[:, 1], table[:, 0]))]


def sgan_time_ranges(sgan_root: str | Path) -> dict[str, tuple[int, int]]:
    """Per part, the frame ids [first, last] of Social GAN's file: the stretch of time it covers."""
    ranges = {}
    for part, name in PARTS.items():
        frames = np.loadtxt(Path(sgan_root) / name, usecols=0, ndmin=1)
        ranges[part] = (int(frames.min()), int(frames.max()))
    return ranges


def cut_parts(obsmat: np.ndarray, ranges: dict[str, tuple[int, int]]) -> dict[str, np.ndarray]:
    """Rows ``frame ped x y`` of each part: test the whole recording (as Social GAN's ``all_data`` file), val from
    the first frame of Social GAN's val part on, train before it. So every annotated row is in test and in exactly
    one of train and val, and the parts cover Social GAN's stretches of time (its resampling ends up to 9 frame
    ids before the annotation does)."""
    frame = obsmat[:, 0]
    val_first = ranges["val"][0]
    if not ranges["train"][1] < val_first <= ranges["test"][1]:
        raise DataFileError(f"Social GAN's ETH parts do not split the recording in time: {ranges}")
    masks = {"test": np.ones(frame.shape, dtype=bool), "train": frame < val_first, "val": frame >= val_first}
    return {part: obsmat[mask][:, [0, 1, 2, 4]] for part, mask in masks.items()}


def format_rows(rows: np.ndarray) -> str:
    """Tab-separated ``frame ped x y``, integers as integers, positions to obsmat's precision."""
    return "".join(f"{int(f)}\t{int(p)}\t{x:.7f}\t{y:.7f}\n" for f, p, x, y in rows)


def write_original(root: str | Path = SHIPPED_ROOT) -> dict[str, str]:
    """Write ``eth_original/``'s three files from its ``obsmat.txt`` and Social GAN's ranges; {path: md5}."""
    root = Path(root)
    obsmat = read_obsmat(root / ORIGINAL_DIR / OBSMAT_NAME)
    sums = {}
    for part, rows in cut_parts(obsmat, sgan_time_ranges(root)).items():
        path = root / ORIGINAL_DIR / PARTS[part]
        path.parent.mkdir(parents=True, exist_ok=True)
        text = format_rows(rows).encode()
        path.write_bytes(text)
        sums[f"{ORIGINAL_DIR}/{PARTS[part]}"] = hashlib.md5(text).hexdigest()
    return sums


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", default=str(SHIPPED_ROOT), help="the data root holding eth_original/obsmat.txt")
    args = parser.parse_args(argv)
    try:
        sums = write_original(args.root)
    except (DataFileError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, digest in sums.items():
        print(f"{digest}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
