"""Validation per recording: what a training change does on the BIWI recordings' validation parts, never the test.

    python results/social/biwi_val.py <cell> <control cell> [--seeds 0,1,2] > results/social/biwi_val.txt

For each fold and seed, evaluates both cells' kept checkpoints (``best.pt`` under
``results/attention_study/runs/<cell>/<fold>_seed<seed>/``) on the fold's validation split (time-split parts of
its training recordings) and prints ADE / FDE on the BIWI recordings' parts (clicked, jittery tracks) and on the
UCY ones (splines) separately, with constant velocity's and the least-squares line's. Why: every fold's validation
split is mostly UCY, so its overall ADE cannot show a change aimed at annotation noise (train.jitter_augment).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from predictor.data.eth_ucy import DataConfig, load_split, resolve_data_root
from predictor.evaluation import baselines
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import scorer_for

RUNS = Path(__file__).resolve().parents[1] / "attention_study" / "runs"
FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")


def errors(pred: np.ndarray, truth: np.ndarray, rows: np.ndarray) -> tuple[float, float]:
    distance = np.linalg.norm(pred[rows] - truth[rows], axis=-1)
    return float(distance.mean()), float(distance[:, -1].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cell")
    parser.add_argument("control")
    parser.add_argument("--seeds", default="1")
    parser.add_argument("--folds", default=",".join(FOLDS))
    args = parser.parse_args()
    torch.set_num_threads(1)
    root = str(resolve_data_root(None))
    print("fold seed part trajectories | cell ADE / FDE | control ADE / FDE | CV ADE / FDE | line ADE / FDE")
    totals: dict[str, list[np.ndarray]] = {"biwi": [], "ucy": []}
    for seed in args.seeds.split(","):
        for fold in args.folds.split(","):
            paths = [RUNS / cell / f"{fold}_seed{seed}" / "checkpoints" / "best.pt"
                     for cell in (args.cell, args.control)]
            if not all(p.exists() for p in paths):
                print(f"{fold} {seed}: not landed ({', '.join(str(p) for p in paths if not p.exists())})")
                continue
            val = load_split(DataConfig(fold=fold, root=root), "val")
            truth = val.future()
            preds = []
            for path in paths:
                model, checkpoint = load_checkpoint(path, "cpu")
                preds.append(predict(model, val, scorer_for(checkpoint, model, None, True, source=str(path)))[0])
            preds += [baselines.constant_velocity(val.observed(), val.pred_len),
                      baselines.linear_fit(val.observed(), val.pred_len)]
            stem = val.file_stem[val.window_index]
            biwi = np.char.startswith(stem.astype(str), "biwi_")
            for part, rows in (("biwi", biwi), ("ucy", ~biwi)):
                figures = [errors(p, truth, rows) for p in preds]
                totals[part].append(np.array(figures))
                print(f"{fold} {seed} {part} {int(rows.sum())} | "
                      + " | ".join(f"{a:.3f} / {f:.3f}" for a, f in figures), flush=True)
    for part, rows in totals.items():
        if rows:
            mean = np.mean(rows, axis=0)
            print(f"mean over {len(rows)} (fold, seed) {part} | " + " | ".join(f"{a:.3f} / {f:.3f}" for a, f in mean))


if __name__ == "__main__":
    main()
