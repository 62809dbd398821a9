"""The evaluation record of a trained checkpoint: the metrics.json of ``pipelines.evaluate``, minus where it ran."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from attention_rl.scorer import limited_label
from predictor.data.eth_ucy import ALL_SCENES, DataConfig, WindowSet, load_split, resolve_data_root
from predictor.evaluation.baselines import fit_sampled_cv
from predictor.evaluation.categories import PerTypeSettings
from predictor.evaluation.record import SAMPLED_CV_SEED, evaluation_record
from predictor.evaluation.separation import SeparationSettings
from predictor.model.network import SocialLSTM


def evaluate_checkpoint(model: SocialLSTM, checkpoint: dict[str, Any], checkpoint_path: Path, scorer: Any,
                        windows: WindowSet, fold: str, kind: str, data_root: str | None, n_samples: int,
                        seed: int, batch_windows: int, max_pairs: int, device: str, best_of: str,
                        sampled_cv: tuple[float, float] | None, per_type: PerTypeSettings | None,
                        separation: SeparationSettings, eth_version: str = "sgan") -> dict[str, Any]:
    """``pipelines.evaluate``'s record of ``windows`` (``kind``: files or eth_ucy) without where it ran.
    Sampled CV's spreads, unless given, are chosen on training windows: the fold's, or for your own files
    every ETH/UCY scene's (``data_root``: the ETH/UCY folder, None for the default); the record says which."""
    spreads_from = ("config" if sampled_cv is not None
                    else "train split" if kind == "eth_ucy" else "all scenes' train split")
    if sampled_cv is None:
        train = load_split(DataConfig(fold=fold if kind == "eth_ucy" else ALL_SCENES,
                                      root=str(resolve_data_root(data_root)), eth_version=eth_version), "train")
        sampled_cv = fit_sampled_cv(train.observed(), train.future(), n_samples, SAMPLED_CV_SEED)
    result = evaluation_record(model, windows, scorer, sampled_cv=sampled_cv, n_samples=n_samples, seed=seed,
                               batch_windows=batch_windows, max_pairs=max_pairs, device=device, best_of=best_of,
                               categories=per_type.categorise(windows) if per_type else None,
                               separation=separation)
    result["baselines"]["sampled_constant_velocity"]["spreads_from"] = spreads_from  # as stage 2 records it
    # scorer_for resolved the file (or rebuilt the control): its source says which
    scorer_label = None if scorer is None else limited_label(
        scorer.source["kind"] if scorer.source["kind"] in ("random", "distance") else scorer.source["path"],
        scorer.nearest_k)
    return {"fold": fold, "data": kind, "eth_version": eth_version if kind == "eth_ucy" else None,
            "model": "social_lstm", "fusion": model.config.fusion, "seed": seed,
            "recipe": "improved" if model.config.stepwise_frames else "paper", **result,
            "checkpoint": str(checkpoint_path), "checkpoint_epoch": checkpoint.get("epoch"),
            "scorer": scorer_label, "scorer_fingerprint": checkpoint.get("scorer_fingerprint")}
