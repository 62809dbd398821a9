"""What averaging several seeds' predictions does (issue 22: FDE and linear floors; a one-off measurement).

    python results/social/ensemble.py <cell> [--seeds 0,1,2] > results/social/ensemble_<cell>.txt

For each fold, the kept checkpoints of one study cell's seeds (``results/attention_study/runs/<cell>/<fold>_seed<s>/
checkpoints/best.pt``) predict the fold's validation and test windows deterministically; the ensemble's prediction
is the mean of the members' positions at each frame (each member rolls out on its own). Printed: each member's
and the ensemble's five-fold ADE / FDE / Col-I on validation and test, and the test figures on static, linear and
interacting pedestrians (TrajNet++ categories), beside constant velocity's. Nothing is chosen on the test scenes:
there is nothing to choose (the members are the cell's seeds, the average is unweighted).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from predictor.data.eth_ucy import DataConfig, load_split
from predictor.evaluation import baselines, metrics
from predictor.evaluation.categories import categorise
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import scorer_for

RUNS = Path(__file__).resolve().parents[1] / "attention_study" / "runs"
FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
KINDS = ("static", "linear", "interacting")


def figures(windows, pred: np.ndarray, masks: dict[str, np.ndarray] | None) -> dict[str, float]:
    truth = np.asarray(windows.future(), dtype=np.float64)
    row = {"ade": metrics.ade(pred, truth), "fde": metrics.fde(pred, truth),
           "col": 100 * metrics.collision_rate(pred, windows.window_start)}
    for key, mask in (masks or {}).items():
        row[key] = metrics.ade(pred[mask], truth[mask]) if mask.any() else float("nan")
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cell")
    parser.add_argument("--seeds", default="0,1,2")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = [int(s) for s in args.seeds.split(",")]
    names = [f"seed {s}" for s in seeds] + ["ensemble", "constant velocity"]
    table: dict[str, dict[str, list[dict[str, float]]]] = {"val": {n: [] for n in names},
                                                            "test": {n: [] for n in names}}
    for fold in FOLDS:
        members = []
        for seed in seeds:
            path = RUNS / args.cell / f"{fold}_seed{seed}" / "checkpoints" / "best.pt"
            if not path.exists():
                raise SystemExit(f"{path}: not landed")
            model, checkpoint = load_checkpoint(path, "cpu")
            members.append((model, scorer_for(checkpoint, model, None, True, source=str(path))))
        for split in ("val", "test"):
            windows = load_split(DataConfig(root=None, fold=fold, cache_dir=".cache/windows"), split)
            preds = [np.asarray(predict(model, windows, scorer, 256, 400_000, 0, device="cpu")[0], dtype=np.float64)
                     for model, scorer in members]
            preds += [np.mean(preds, axis=0),
                      baselines.constant_velocity(np.asarray(windows.observed(), dtype=np.float64), windows.pred_len)]
            masks = None
            if split == "test":
                cats, _ = categorise(windows, cache_dir=".cache/categories")
                masks = {k: v for k, v in cats.masks().items() if k in KINDS}
            for name, pred in zip(names, preds):
                table[split][name].append(figures(windows, pred, masks))
            print(f"{fold} {split}: " + ", ".join(f"{n} {r[-1]['ade']:.4f}/{r[-1]['fde']:.4f}/{r[-1]['col']:.1f} %"
                                                  for n, r in table[split].items()), flush=True)
    print(f"\n{args.cell}, five-fold means | val ADE / FDE / Col-I | test ADE / FDE / Col-I | "
          + " | ".join(KINDS))
    for name in names:
        v = {k: np.mean([r[k] for r in table["val"][name]]) for k in ("ade", "fde", "col")}
        t = {k: np.mean([r[k] for r in table["test"][name]]) for k in ("ade", "fde", "col", *KINDS)}
        print(f"{name} | {v['ade']:.4f} / {v['fde']:.4f} / {v['col']:.1f} % | {t['ade']:.4f} / {t['fde']:.4f} / "
              f"{t['col']:.1f} % | " + " | ".join(f"{t[k]:.4f}" for k in KINDS))
    print("\nper fold test ADE / FDE: " + "; ".join(
        f"{f} " + ", ".join(f"{table['test'][n][k]['ade']:.3f}/{table['test'][n][k]['fde']:.3f}" for n in names)
        for k, f in enumerate(FOLDS)))


if __name__ == "__main__":
    main()
