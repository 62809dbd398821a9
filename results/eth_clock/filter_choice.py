"""How many of the last observed points the input filter fits a line through, chosen on validation only.

    python results/eth_clock/filter_choice.py > results/eth_clock/filter_choice.txt

Each shipped model (``<fold>_crowd``, ``<fold>_none``) on its fold's validation split, with Social GAN's ETH parts
and with BIWI's annotation (the ETH fold's validation has no ETH part), deterministic ADE / FDE: the filter off
(``denoise_last=0``) and through the last 3-8 points (``predictor/model/denoise.py``). Then, per setting, the
paired difference from off over the (fold, fusion) pairs with its 95 % t interval (Social GAN's parts; the
original's in brackets). The weights are the same in every row: the filter is not trained through.
"""
from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

from predictor.data.eth_ucy import DataConfig, load_split
from predictor.evaluation.study import paired_interval
from predictor.model.denoise import lag_one_correlation
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import scorer_for

ASSETS = Path(__file__).resolve().parents[2] / "predictor" / "assets"
FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
SETTINGS = (0, 3, 4, 5, 6, 7, 8)


def main() -> None:
    torch.set_num_threads(1)
    ade: dict[tuple[str, str, str, int], float] = {}
    print("fold fusion eth_version windows_filtered | " + " | ".join(f"last {m}: ADE / FDE" for m in SETTINGS))
    for fold in FOLDS:
        for fusion in ("crowd", "none"):
            path = ASSETS / f"{fold}_{fusion}.pt"
            model, checkpoint = load_checkpoint(path, "cpu")
            scorer = scorer_for(checkpoint, model, None, True, source=str(path))
            for version in ("sgan", "original") if fold != "eth" else ("sgan",):
                windows = load_split(DataConfig(fold=fold, eth_version=version, cache_dir=None), "val")
                truth = windows.future().astype(np.float64)
                noisy = lag_one_correlation(windows.observed(), windows.window_start) < 0
                cells = []
                for last in SETTINGS:
                    model.config = dataclasses.replace(model.config, denoise_last=last)
                    det, _ = predict(model, windows, scorer, 256, 400_000, 0, 0, "cpu")
                    error = np.linalg.norm(det - truth, axis=-1)
                    ade[fold, fusion, version, last] = float(error.mean())
                    cells.append(f"{error.mean():.4f} / {error[:, -1].mean():.4f}")
                print(f"{fold} {fusion} {version} {noisy.mean():.2f} | " + " | ".join(cells), flush=True)
    for last in SETTINGS[1:]:
        parts = []
        for version in ("sgan", "original"):
            keys = [(f, u) for f in FOLDS for u in ("crowd", "none") if (f, u, version, last) in ade]
            diff = [100 * (ade[f, u, version, last] - ade[f, u, version, 0]) / ade[f, u, version, 0] for f, u in keys]
            mean, lo, hi, _ = paired_interval(np.array(diff))
            parts.append(f"{version} {mean:+.2f} % [{lo:+.2f}, {hi:+.2f}] over {len(keys)} pairs")
        print(f"last {last}: val ADE against off: " + "; ".join(parts))


if __name__ == "__main__":
    sys.exit(main())
