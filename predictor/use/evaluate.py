"""The evaluation record of a trained checkpoint: the metrics.json of ``pipelines.evaluate``, minus where it ran."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from attention_rl.scorer import limited_label
from predictor.data.eth_ucy import WindowSet
from predictor.evaluation.categories import Categories
from predictor.evaluation.record import evaluation_record
from predictor.model.network import SocialLSTM
from predictor.model.separation import SeparationSettings
from predictor.training.checkpoint import recipe_of


def checkpoint_record(model: SocialLSTM, checkpoint: dict[str, Any], checkpoint_path: Path, scorer: Any,
                      windows: WindowSet, n_samples: int, seed: int, batch_windows: int, max_pairs: int,
                      device: str = "cpu", best_of: str = "pedestrian",
                      sampled_cv: tuple[float, float] | None = None, categories: Categories | None = None,
                      separation: SeparationSettings | None = None) -> dict[str, Any]:
    """The model's figures on ``windows`` (:func:`predictor.evaluation.record.evaluation_record`: the baselines
    on the same windows included) and what it was: fusion, recipe, checkpoint, scorer."""
    result = evaluation_record(model, windows, scorer, sampled_cv=sampled_cv, n_samples=n_samples, seed=seed,
                               batch_windows=batch_windows, max_pairs=max_pairs, device=device, best_of=best_of,
                               categories=categories, separation=separation)
    return {"model": "social_lstm", "fusion": model.config.fusion, "seed": seed, "recipe": recipe_of(checkpoint, model),
            **result, "checkpoint": str(checkpoint_path), "checkpoint_epoch": checkpoint.get("epoch"),
            "scorer": None if scorer is None else limited_label(
                scorer.source["kind"] if scorer.source["kind"] in ("random", "distance") else scorer.source["path"],
                scorer.nearest_k),  # scorer_for resolved the file (or rebuilt the control): its source says which
            "scorer_fingerprint": checkpoint.get("scorer_fingerprint")}
