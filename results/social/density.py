"""Why the UNIV fold: its test crowds are denser than any of its training scenes, and there the model brakes.

    python results/social/density.py > results/social/density.txt

Prints (1) per fold and split, how many others stand in a walker's 4 m social grid at its last observed frame
(mean, 90th percentile, maximum) and (2) on the UNIV test scenes, for the shipped UNIV attention model, the
all-scene one (trained on the train parts of the UNIV recordings too: a diagnostic, not a fold figure) and
constant velocity, how far the linear and interacting walkers are predicted to go along their last heading by
the 12th step, against the truth, with and without their neighbours. Reads the shipped data and models only.
"""

from __future__ import annotations

import numpy as np
import torch

from predictor.data.eth_ucy import DataConfig, load_split, resolve_data_root
from predictor.evaluation import baselines
from predictor.evaluation.categories import PerTypeSettings
from predictor.evaluation.record import alone
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import resolve_checkpoint, scorer_for

GRID_HALF_SIDE = 2.0  # metres: the recipe's 4 m grid around each walker


def grid_neighbours(windows) -> np.ndarray:
    """Per trajectory, how many others of its window stand in its grid at the last observed frame."""
    last = windows.positions[:, windows.obs_len - 1]
    counts = []
    for w in range(len(windows)):
        p = last[windows.window_start[w]:windows.window_start[w + 1]]
        inside = (np.abs(p[None] - p[:, None]) < GRID_HALF_SIDE).all(-1)
        counts.append(inside.sum(1) - 1)
    return np.concatenate(counts)


def along_and_error(pred: np.ndarray, windows, mask: np.ndarray) -> tuple[float, float]:
    """Mean distance along the last observed heading at step 12, and the mean final displacement error."""
    obs, truth = windows.observed(), windows.future()
    step = obs[:, -1] - obs[:, -2]
    heading = step / np.maximum(np.linalg.norm(step, axis=-1), 1e-6)[:, None]
    along = ((pred[mask, -1] - obs[mask, -1]) * heading[mask]).sum(-1)
    return float(along.mean()), float(np.linalg.norm(pred[mask, -1] - truth[mask, -1], axis=-1).mean())


def main() -> None:
    torch.set_num_threads(1)
    root = str(resolve_data_root(None))
    print("fold split trajectories grid_neighbours_mean p90 max")
    for fold in ("eth", "hotel", "univ", "zara1", "zara2"):
        for split in ("train", "val", "test"):
            n = grid_neighbours(load_split(DataConfig(fold=fold, root=root), split))
            print(f"{fold} {split} {len(n)} {n.mean():.2f} {np.percentile(n, 90):.0f} {n.max()}")
    test = load_split(DataConfig(fold="univ", root=root), "test")
    masks = PerTypeSettings().categorise(test).masks()
    print("\nUNIV test, step 12: model / type / along heading m (truth) / FDE m")
    preds = {"constant velocity": baselines.constant_velocity(test.observed(), test.pred_len)}
    for name in ("univ_embed", "all_scenes"):
        path = resolve_checkpoint(f"predictor/assets/{name}.pt")
        model, checkpoint = load_checkpoint(path, "cpu")
        scorer = scorer_for(checkpoint, model, None, True, source=str(path))
        preds[name] = predict(model, test, scorer)[0]
        preds[f"{name} alone"] = predict(model, alone(test), scorer)[0]
    truth_along = {kind: along_and_error(test.future(), test, masks[kind])[0] for kind in ("linear", "interacting")}
    for name, pred in preds.items():
        for kind in ("linear", "interacting"):
            along, fde = along_and_error(pred, test, masks[kind])
            print(f"{name} / {kind} / {along:.2f} ({truth_along[kind]:.2f}) / {fde:.3f}")


if __name__ == "__main__":
    main()
