"""Why the BIWI scenes: their tracks jitter, the UCY ones do not, and the folds that test on BIWI train on UCY.

    python results/social/annotation_noise.py > results/social/annotation_noise.txt

Prints (1) per recording part (each fold's training and test files), the median length of the second difference of
the observed positions (|x_{t+1} - 2 x_t + x_{t-1}|, m) and the lag-one correlation of successive changes of step
(-0.5 for white noise on a straight path, positive for smooth turns and speed changes), and (2) per fold and split,
ADE / FDE of a straight line whose velocity is the least-squares slope through the last m observed points (m = 2
is constant velocity), continued from the last observed point. Observed frames only enter the predictions.
"""

from __future__ import annotations

import numpy as np

from predictor.data.eth_ucy import DataConfig, load_split, resolve_data_root

FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
POINTS = (2, 3, 4, 5, 8)


def jitter_figures(observed: np.ndarray) -> tuple[float, float]:
    steps = np.diff(observed, axis=1)
    changes = np.diff(steps, axis=1)
    lag_one = (changes[:, 1:] * changes[:, :-1]).sum(-1).mean() / (changes**2).sum(-1).mean()
    return float(np.median(np.linalg.norm(changes, axis=-1))), float(lag_one)


def fitted_line(observed: np.ndarray, points: int, pred_len: int) -> np.ndarray:
    last = observed[:, -points:]
    t = np.arange(points) - (points - 1) / 2
    velocity = np.einsum("t,ntc->nc", t, last - last.mean(1, keepdims=True)) / (t**2).sum()
    return observed[:, -1:] + np.arange(1, pred_len + 1)[None, :, None] * velocity[:, None]


def main() -> None:
    root = str(resolve_data_root(None))
    print("part trajectories median_second_difference_m lag_one_correlation")
    seen: set[str] = set()
    for fold in FOLDS:
        for split in ("train", "test"):
            windows = load_split(DataConfig(fold=fold, root=root), split)
            stems = windows.file_stem[windows.window_index].astype(str)
            for stem in sorted(set(stems) - seen):
                seen.add(stem)
                median, lag_one = jitter_figures(windows.observed()[stems == stem].astype(np.float64))
                print(f"{stem} {int((stems == stem).sum())} {median:.3f} {lag_one:+.2f}")
    print("\nfold split trajectories | ADE / FDE of the line through the last m observed points, m = "
          + ", ".join(map(str, POINTS)))
    for split in ("train", "val", "test"):
        for fold in FOLDS:
            windows = load_split(DataConfig(fold=fold, root=root), split)
            observed, truth = windows.observed().astype(np.float64), windows.future().astype(np.float64)
            cells = []
            for m in POINTS:
                error = np.linalg.norm(fitted_line(observed, m, windows.pred_len) - truth, axis=-1)
                cells.append(f"{error.mean():.3f} / {error[:, -1].mean():.3f}")
            print(f"{fold} {split} {len(observed)} | " + " | ".join(cells))


if __name__ == "__main__":
    main()
