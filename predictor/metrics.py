"""ADE / FDE: the one implementation every report, test and training loop uses.

Conventions (Social GAN, and most later work):
- ADE of a trajectory = mean over the predicted steps of the Euclidean error; FDE = error at the last step.
- A split's (fold's) figure is the mean over *all* its trajectories pooled, not a mean of per-file means.
- best-of-K: for each trajectory the minimum over the K samples, ADE and FDE minimised *separately*
  (the sample with the best ADE need not be the one with the best FDE), then averaged over trajectories.
Inputs may be numpy arrays or (CPU/GPU, with or without grad) torch tensors; outputs are numpy.
"""
from __future__ import annotations

from typing import Any

import numpy as np


def _as_numpy(array: Any) -> np.ndarray:
    if hasattr(array, "detach"):  # torch tensor, without importing torch here
        array = array.detach().cpu().numpy()
    return np.asarray(array, dtype=np.float64)


def _check_pair(pred: np.ndarray, truth: np.ndarray) -> None:
    if pred.shape[-1] != 2 or pred.shape[-truth.ndim:] != truth.shape or truth.ndim != 3:
        raise ValueError(f"prediction shape {pred.shape} does not match truth shape {truth.shape} "
                         "(expected (..., N, T, 2) and (N, T, 2))")


def displacement_errors(pred: Any, truth: Any) -> np.ndarray:
    """(N, T) Euclidean distance between prediction and ground truth at each step (also (K, N, T))."""
    pred, truth = _as_numpy(pred), _as_numpy(truth)
    _check_pair(pred, truth)
    return np.linalg.norm(pred - truth, axis=-1)


def ade_per_trajectory(pred: Any, truth: Any) -> np.ndarray:
    return displacement_errors(pred, truth).mean(axis=-1)


def fde_per_trajectory(pred: Any, truth: Any) -> np.ndarray:
    return displacement_errors(pred, truth)[..., -1]


def ade(pred: Any, truth: Any) -> float:
    """Average displacement error (m), mean over trajectories and steps."""
    return float(ade_per_trajectory(pred, truth).mean())


def fde(pred: Any, truth: Any) -> float:
    """Final displacement error (m), mean over trajectories of the error at the last step."""
    return float(fde_per_trajectory(pred, truth).mean())


def best_of_k(samples: Any, truth: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per-trajectory min over K samples (K, N, T, 2): (min ADE (N,), min FDE (N,)), minimised separately."""
    samples = _as_numpy(samples)
    if samples.ndim != 4:
        raise ValueError(f"samples must be (K, N, T, 2), got shape {samples.shape}")
    errors = displacement_errors(samples, truth)  # (K, N, T)
    return errors.mean(axis=-1).min(axis=0), errors[..., -1].min(axis=0)


def aggregate_per_file(ade_values: Any, fde_values: Any, file_of_traj: Any) -> dict[str, dict[str, float]]:
    """Per-trajectory ADE/FDE (N,) grouped by file: {stem: {"ade", "fde", "n_trajectories"}}."""
    ade_values, fde_values = _as_numpy(ade_values).reshape(-1), _as_numpy(fde_values).reshape(-1)
    files = np.asarray(file_of_traj).reshape(-1)
    if not (ade_values.shape == fde_values.shape == files.shape):
        raise ValueError(f"per-trajectory values {ade_values.shape}/{fde_values.shape} and files "
                         f"{files.shape} "
                         "must have the same length")
    stems, inverse, counts = np.unique(files, return_inverse=True, return_counts=True)
    ade_sum = np.bincount(inverse, weights=ade_values, minlength=stems.size)
    fde_sum = np.bincount(inverse, weights=fde_values, minlength=stems.size)
    return {str(s): {"ade": float(a / c), "fde": float(f / c), "n_trajectories": int(c)}
            for s, a, f, c in zip(stems, ade_sum, fde_sum, counts)}


def per_file_metrics(pred: Any, truth: Any, file_of_traj: Any) -> dict[str, dict[str, float]]:
    """Deterministic ADE/FDE per file: {stem: {"ade", "fde", "n_trajectories"}}."""
    errors = displacement_errors(pred, truth)
    return aggregate_per_file(errors.mean(axis=-1), errors[:, -1], file_of_traj)


def summary(pred: Any, truth: Any, file_of_traj: Any | None = None) -> dict[str, Any]:
    """Pooled ADE/FDE of a split (the fold's figure), with the per-file breakdown when files are given."""
    errors = displacement_errors(pred, truth)
    out: dict[str, Any] = {"ade": float(errors.mean()), "fde": float(errors[:, -1].mean()),
                           "n_trajectories": int(errors.shape[0])}
    if file_of_traj is not None:
        out["per_file"] = aggregate_per_file(errors.mean(axis=-1), errors[:, -1], file_of_traj)
    return out
