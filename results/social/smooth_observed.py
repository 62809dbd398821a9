"""Smooth the rough observed tracks before the shipped model reads them? (issue 22: FDE; annotation noise)

    python results/social/smooth_observed.py > results/social/smooth_observed.txt

The BIWI recordings jitter by about 1.5 cm (results/social/README.md, "Annotation noise"); a model trained on
UCY's splines takes a jittering last step for the velocity. Training with noise traded the BIWI scenes against the
UCY ones. This asks the test-time question instead, with nothing retrained: replace the observed track of every
walker whose observed roughness (``observed_roughness``: RMS second difference / dt^2, observed frames only) is
above a threshold by its least-squares polynomial fit over the 8 observed frames (degree 1 or 2), evaluated at
the same frames, and predict from that. Every walker of the window is treated alike (neighbours included); the
future frames are never read. Chosen on the validation splits (five-fold mean ADE, and the BIWI and UCY parts
apart), never on a test scene; the test figures of every setting are printed beside.
A one-off check on the shipped models (``predictor/assets/<fold>_embed.pt``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from predictor.data.eth_ucy import DataConfig, load_split
from predictor.evaluation import metrics
from predictor.evaluation.categories import categorise
from predictor.model.improved import observed_roughness
from predictor.model.rollout import predict
from predictor.training.checkpoint import load_checkpoint
from predictor.use.api import scorer_for

FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
SETTINGS = [(None, 0)] + [(t, d) for d in (1, 2) for t in (0.6, 0.45, 0.35, 0.0)]


def smoothing_matrix(n: int, degree: int) -> np.ndarray:
    """(n, n) hat matrix of the least-squares polynomial of ``degree`` through n equally spaced points."""
    t = np.arange(n, dtype=np.float64)
    vander = np.vander(t, degree + 1)
    return vander @ np.linalg.pinv(vander)


def smoothed(windows, threshold: float | None, degree: int):
    """A copy of ``windows`` whose rough observed tracks are replaced by their fit (the future kept as is)."""
    if threshold is None:
        return windows, 0.0
    obs_len = int(windows.obs_len)
    obs = np.asarray(windows.positions[:, :obs_len], dtype=np.float64)
    rough = observed_roughness(torch.from_numpy(obs), float(windows.dt)).numpy() > threshold
    positions = np.array(windows.positions, copy=True)
    fit = np.einsum("ij,njk->nik", smoothing_matrix(obs_len, degree), obs[rough])
    positions[rough, :obs_len] = fit.astype(positions.dtype)
    return dataclasses.replace(windows, positions=positions), float(rough.mean())


def main() -> None:
    torch.set_num_threads(1)
    rows: dict[tuple, dict[str, dict[str, float]]] = {s: {} for s in SETTINGS}
    for fold in FOLDS:
        model, checkpoint = load_checkpoint(f"predictor/assets/{fold}_embed.pt", "cpu")
        scorer = scorer_for(checkpoint, model)
        val = load_split(DataConfig(root=None, fold=fold, cache_dir=".cache/windows"), "val")
        test = load_split(DataConfig(root=None, fold=fold, cache_dir=".cache/windows"), "test")
        cats, _ = categorise(test, cache_dir=".cache/categories")
        masks = {k: v for k, v in cats.masks().items() if k in ("static", "linear", "interacting")}
        biwi = np.char.startswith(val.file_stem[val.window_index].astype(str), "biwi_")
        for setting in SETTINGS:
            out: dict[str, float] = {}
            for split, windows in (("val", val), ("test", test)):
                seen, share = smoothed(windows, *setting)
                det, _ = predict(model, seen, scorer, 256, 400_000, 0, device="cpu")
                det = np.asarray(det, dtype=np.float64)
                truth = np.asarray(windows.future(), dtype=np.float64)
                out[f"{split}_ade"], out[f"{split}_fde"] = metrics.ade(det, truth), metrics.fde(det, truth)
                out[f"{split}_share"] = share
                if split == "val":
                    for part, rows_of in (("biwi", biwi), ("ucy", ~biwi)):
                        out[f"val_{part}"] = metrics.ade(det[rows_of], truth[rows_of]) if rows_of.any() else np.nan
                else:
                    out["test_col"] = metrics.collision_rate(det, windows.window_start)
                    for key, mask in masks.items():
                        out[key] = metrics.ade(det[mask], truth[mask])
            rows[setting][fold] = out
            print(f"{fold} threshold={setting[0]} degree={setting[1]}: smoothed {100 * out['val_share']:.0f} % of val, "
                  f"{100 * out['test_share']:.0f} % of test; val {out['val_ade']:.4f} (biwi {out['val_biwi']:.4f}, "
                  f"ucy {out['val_ucy']:.4f}); test {out['test_ade']:.4f} / {out['test_fde']:.4f}", flush=True)
    print("\nthreshold (m/s^2) | degree | val ADE (five-fold) | val BIWI parts | val UCY parts | test ADE / FDE | "
          "Col-I | static | linear | interacting | ETH | HOTEL")
    for setting in SETTINGS:
        m = {k: np.nanmean([rows[setting][f][k] for f in FOLDS]) for k in rows[setting]["eth"]}
        eth, hotel = rows[setting]["eth"], rows[setting]["hotel"]
        print(f"{setting[0]} | {setting[1]} | {m['val_ade']:.4f} | {m['val_biwi']:.4f} | {m['val_ucy']:.4f} | "
              f"{m['test_ade']:.4f} / {m['test_fde']:.4f} | {100 * m['test_col']:.1f} % | {m['static']:.4f} | "
              f"{m['linear']:.4f} | {m['interacting']:.4f} | {eth['test_ade']:.3f} / {eth['test_fde']:.3f} | "
              f"{hotel['test_ade']:.3f} / {hotel['test_fde']:.3f}")


if __name__ == "__main__":
    main()
