"""The input filter off and on, on the test scenes it acts on (for the record: the choice was made on validation,
filter_choice.py). The same weights in both columns; deterministic ADE / FDE and best-of-20.

    python results/eth_clock/filter_test.py > results/eth_clock/filter_test.txt
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from predictor.data.eth_ucy import DataConfig, load_split
from predictor.evaluation.record import sample_metrics
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import scorer_for

ASSETS = Path(__file__).resolve().parents[2] / "predictor" / "assets"


def main() -> None:
    torch.set_num_threads(1)
    print("test scene, model: filter off | filter on (last 5)")
    for fold, version in (("eth", "sgan"), ("eth", "original"), ("hotel", "sgan")):
        windows = load_split(DataConfig(fold=fold, eth_version=version, cache_dir=None), "test")
        truth = windows.future().astype(np.float64)
        for fusion in ("crowd", "none"):
            path = ASSETS / f"{fold}_{fusion}.pt"
            model, checkpoint = load_checkpoint(path, "cpu")
            scorer = scorer_for(checkpoint, model, None, True, source=str(path))
            cells = []
            for last in (0, 5):
                model.config = dataclasses.replace(model.config, denoise_last=last)
                det, draws = predict(model, windows, scorer, 256, 400_000, 20, 0, "cpu")
                error = np.linalg.norm(det - truth, axis=-1)
                _, best_ade, best_fde = sample_metrics(draws, windows, "pedestrian")
                cells.append(f"{error.mean():.3f} / {error[:, -1].mean():.3f}, best-of-20 {best_ade.mean():.3f} / "
                             f"{best_fde.mean():.3f}")
            print(f"{fold} ({version}), {fusion}: " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
