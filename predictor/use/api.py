"""Predict with a trained stage 2 model on your own trajectories (DataFrame or file).

```python
predictor = Predictor.load("outputs/stage2/<run>/checkpoints/best.pt")   # scorer_path=None: the shipped one
table = predictor.predict(df)            # df: columns frame, ped, x, y (meters, one frame every 0.4 s)
```

The pedestrians present in all ``obs_len`` frames ending at one frame are a scene, predicted together. sigma and
rho are each step's one-step Gaussian given the mean rollout so far (not accumulated over the steps).
"""
from __future__ import annotations

import functools
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from attention_rl.scorer import SHIPPED_SCORER, FrozenScorer, load_scorer
from predictor.data.ndjson import NDJSON_SUFFIX, write_ndjson
from predictor.data.own_files import FilesConfig, Scenes, observed_scenes, prepare_table, read_file
from predictor.evaluation.separation import SeparationSettings, separate
from predictor.model.denoise import denoise_observed
from predictor.model.modes import hypotheses
from predictor.model.network import Gaussian2D, PairIndex, RolloutResult, SocialLSTM
from predictor.model.rollout import rollout, sample_rollouts
from predictor.training.attention_cache import scorer_fingerprint
from predictor.training.checkpoint import load_checkpoint

logger = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CHECKPOINT = REPO_ROOT / "predictor" / "assets" / "all_scenes.pt"
DEFAULT_SCORER = SHIPPED_SCORER
PREDICTION_COLUMNS = ("frame", "ped", "step", "x", "y", "sigma_x", "sigma_y", "rho")
ATTENTION_COLUMNS = ("frame", "ped", "neighbor", "weight")
SAMPLE_COLUMNS = ("frame", "ped", "sample", "probability", "step", "x", "y")
BATCH_SCENES = 256  # scenes per rollout call (memory bound in sliding mode)
MAX_PAIRS = 400_000  # padded (target, neighbour) slots per rollout call, as predictor.training.loop's evaluation
SHORT_TRACKS_LOGGED = 20  # the log names this many too-short tracks; the report lists them all


class ScorerMismatchError(ValueError):
    """The scorer given is not the one the checkpoint was trained with."""


def resolve_checkpoint(path: str | os.PathLike | None) -> Path:
    """The checkpoint file (default: the shipped ``predictor/assets/all_scenes.pt``) or a clear error."""
    chosen = Path(path).expanduser() if path not in (None, "") else DEFAULT_CHECKPOINT
    if not chosen.is_file():
        if path in (None, ""):
            raise FileNotFoundError(
                f"checkpoint: the default model {DEFAULT_CHECKPOINT} does not exist yet (no trained model ships "
                f"with this checkout); train one with `python -m pipelines.stage2_predict` and pass "
                f"checkpoint=outputs/stage2/<run>/checkpoints/best.pt")
        raise FileNotFoundError(f"checkpoint={str(path)!r}: no such file")
    return chosen


def shipped_scorer(fingerprint: str | None, nearest_k: int | None = None) -> Path:
    """The shipped scorer file whose fingerprint matches (so a shipped model outlives a new default scorer)."""
    if fingerprint is not None and DEFAULT_SCORER.parent.is_dir():
        others = sorted(p for p in DEFAULT_SCORER.parent.glob("scorer*.pt") if p != DEFAULT_SCORER)
        for candidate in [DEFAULT_SCORER, *others]:
            if (candidate.is_file()
                    and _file_fingerprint(str(candidate), candidate.stat().st_mtime_ns, nearest_k) == fingerprint):
                return candidate
    return DEFAULT_SCORER


@functools.lru_cache(maxsize=16)
def _file_fingerprint(path: str, mtime_ns: int, nearest_k: int | None = None) -> str:
    """A scorer file's fingerprint, read once per file version (a run asks for it several times)."""
    return scorer_fingerprint(load_scorer(path).restrict(nearest_k))


def scorer_for(checkpoint: dict[str, Any], model: SocialLSTM, scorer_path: str | os.PathLike | None = None,
               check_fingerprint: bool = True, source: str = "checkpoint") -> FrozenScorer | None:
    """The scorer the checkpoint needs (None for fusion=none), checked against the fingerprint it stores."""
    fusion = model.config.fusion
    if not model.config.uses_attention:
        if scorer_path:
            logger.info("%s has fusion=none: scorer.path=%s is not used", source, scorer_path)
        return None
    want = checkpoint.get("scorer_fingerprint")
    recipe = checkpoint.get("scorer_source") or {}
    if scorer_path in (None, "") and recipe.get("kind") in ("random", "distance"):
        # a control of the attention study: rebuilt from its recipe, then checked like a file
        from attention_rl.scorer import build_scorer

        control = build_scorer(**{k: v for k, v in recipe.items() if k != "path"})
        if want is not None and scorer_fingerprint(control) != want:
            raise ScorerMismatchError(f"{source} was trained with a {recipe['kind']} scorer of fingerprint "
                                      f"{want[:16]}..., but rebuilding it gives another one")
        return control
    nearest_k = recipe.get("nearest_k")  # the checkpoint's scorer attended to its k nearest neighbours only
    if scorer_path in (None, ""):
        path = shipped_scorer(want, nearest_k)
    else:
        path = Path(scorer_path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(
            f"{source} has fusion={fusion!r} and needs the scorer it was trained with, but there is no scorer "
            f"file at {path}; pass scorer.path=<stage 1 run>/scorer.pt (the one used to train it)")
    scorer = load_scorer(path).restrict(nearest_k)
    got = scorer_fingerprint(scorer)
    if want is None:
        logger.warning("%s records no scorer fingerprint: cannot check that %s is its scorer", source, path)
    elif want != got:
        message = (f"{source} was trained with the scorer of fingerprint {want[:16]}..., but {path} has "
                   f"{got[:16]}...; pass scorer.path=<the scorer used to train it>")
        if check_fingerprint:
            raise ScorerMismatchError(message + " (or scorer.check_fingerprint=false to use it anyway)")
        logger.warning("%s (used anyway: scorer.check_fingerprint=false)", message)
    return scorer


@torch.no_grad()
def rollout_with_gaussians(model: SocialLSTM, observed: torch.Tensor, pairs: PairIndex,
                           scorer: FrozenScorer | None, obs_len: int, pred_len: int,
                           dt: float) -> tuple[RolloutResult, Gaussian2D, torch.Tensor]:
    """The deterministic rollout, each step's Gaussian (N, pred_len) and the means they imply; the paper
    model's come from one teacher-forced pass over the inputs its rollout fed."""
    result = rollout(model, observed, pairs, scorer, obs_len, pred_len, dt)
    frames = torch.cat([result.inputs, result.predictions[:, -1:]], dim=1)  # the last frame is never fed
    if result.gaussians is not None:  # the `improved` model's rollout carries its (world) Gaussians
        return result, result.gaussians, frames[:, obs_len - 1:-1] + result.gaussians.mu
    was_training = model.training
    model.eval()
    try:
        raw = model(frames, pairs, result.attention)
    finally:
        model.train(was_training)
    gaussian = model.gaussian(raw[:, obs_len - 1:])
    means = frames[:, obs_len - 1:-1] + gaussian.mu
    return result, gaussian, means


@dataclass
class PredictionResult:
    """Predictions, attention, the scenes they come from and a report of what was (not) predicted."""

    predictions: pd.DataFrame  # PREDICTION_COLUMNS
    attention: pd.DataFrame  # ATTENTION_COLUMNS
    scenes: Scenes
    table: pd.DataFrame  # the prepared input (meters, dt grid) the scenes were cut from
    report: dict = field(default_factory=dict)
    samples: pd.DataFrame | None = None  # SAMPLE_COLUMNS: K futures per pedestrian (n_samples=K), else None

    def write(self, output: str | os.PathLike) -> tuple[Path, Path]:
        """``output`` (CSV, or ndjson for ``*.ndjson``) and the attention (and samples) files beside it."""
        output = Path(output)
        output.parent.mkdir(parents=True, exist_ok=True)
        attention_path = output.with_name(f"{output.stem}_attention.csv")
        ndjson = output.suffix.lower() == NDJSON_SUFFIX
        step, dt = self.table.attrs.get("frame_step") or 1, self.report["dt"]
        obs_len = int(self.scenes.positions.shape[1])
        if ndjson:
            write_ndjson(self.predictions.assign(sample=0), output, int(step), float(dt), obs_len)
        else:
            self.predictions.to_csv(output, index=False)
        self.attention.to_csv(attention_path, index=False)
        if self.samples is not None:
            if ndjson:
                write_ndjson(self.samples, self.samples_path(output), int(step), float(dt), obs_len)
            else:
                self.samples.to_csv(self.samples_path(output), index=False)
        return output, attention_path

    @staticmethod
    def samples_path(output: str | os.PathLike) -> Path:
        output = Path(output)
        suffix = NDJSON_SUFFIX if output.suffix.lower() == NDJSON_SUFFIX else ".csv"
        return output.with_name(f"{output.stem}_samples{suffix}")

    def plot(self, path: str | os.PathLike, frame: int | None = None) -> Path:
        """The scene ending at ``frame`` (default: the last one), by :func:`predictor.use.plotting.plot_scene`."""
        from predictor.use.plotting import plot_scene

        return plot_scene(self, Path(path), frame)


class Predictor:
    """A stage 2 model (and its scorer) ready to predict on tables of your own."""

    def __init__(self, model: SocialLSTM, scorer: FrozenScorer | None = None, data: FilesConfig | None = None,
                 device: str = "cpu", source: str = "model", separation: SeparationSettings | None = None) -> None:
        if model.config.uses_attention and scorer is None:
            raise ValueError(f"{source}: fusion={model.config.fusion!r} needs a scorer")
        self.model = model.to(device).eval()
        self.scorer = scorer.to(device) if scorer is not None else None
        self.data = data or FilesConfig()
        self.device = device
        self.source = source
        # on: the mean predictions of each scene pushed apart where two people would overlap
        self.separation = separation or SeparationSettings()

    @classmethod
    def load(cls, checkpoint_path: str | os.PathLike | None = None, scorer_path: str | os.PathLike | None = None,
             data: FilesConfig | None = None, device: str = "cpu", check_fingerprint: bool = True,
             separation: SeparationSettings | None = None) -> "Predictor":
        """Model from a checkpoint (default: the shipped one) with the scorer it was trained with."""
        path = resolve_checkpoint(checkpoint_path)
        model, checkpoint = load_checkpoint(path, device)
        scorer = scorer_for(checkpoint, model, scorer_path, check_fingerprint, source=str(path))
        return cls(model, scorer, data, device, source=str(path), separation=separation)

    def predict(self, df: pd.DataFrame, sliding: bool = False) -> pd.DataFrame:
        """Predictions (columns ``PREDICTION_COLUMNS``) for a table with columns frame, ped, x, y."""
        return self.predict_result(df, sliding).predictions

    def predict_file(self, path: str | os.PathLike, sliding: bool = False) -> pd.DataFrame:
        """Predictions for a trajectory file, read with this predictor's data options."""
        return self.predict_file_result(path, sliding).predictions

    def predict_file_result(self, path: str | os.PathLike, sliding: bool = False,
                            n_samples: int = 0) -> PredictionResult:
        table = read_file(path, self.data)  # delimiter, homography, frame_step / resampling applied here
        return self._predict_prepared(table, sliding, str(path), n_samples=n_samples)

    def predict_result(self, df: pd.DataFrame, sliding: bool = False, source: str = "DataFrame",
                       pred_len: int | None = None, n_samples: int = 0) -> PredictionResult:
        """Predictions, attention and report for a table; ``pred_len`` rolls out further, ``n_samples=K`` adds K
        futures per pedestrian (a multimodal head's likeliest hypotheses, else draws of its Gaussians)."""
        return self._predict_prepared(prepare_table(df, self.data, source), sliding, source, pred_len, n_samples)

    def _predict_prepared(self, table: pd.DataFrame, sliding: bool, source: str,
                          pred_len: int | None = None, n_samples: int = 0) -> PredictionResult:
        obs_len, dt = self.data.obs_len, self.data.step_seconds
        if pred_len is None:
            pred_len = self.data.pred_len
        elif isinstance(pred_len, bool) or not isinstance(pred_len, (int, np.integer)) or pred_len < 1:
            raise ValueError(f"pred_len={pred_len!r} must be a positive integer or None")
        pred_len = int(pred_len)
        heads = self.model.config.modes
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0 or (
                heads and n_samples > heads):
            raise ValueError(f"n_samples={n_samples!r} must be an integer >= 0"
                             + (f" and at most this model's {heads} hypotheses" if heads else ""))
        if n_samples and heads and pred_len != self.model.config.mode_steps:
            raise ValueError(f"n_samples: the multimodal head predicts {self.model.config.mode_steps} steps, "
                             f"not pred_len={pred_len}")
        scenes = observed_scenes(table, obs_len, sliding)
        report = dict(scenes.report)
        _log_coverage(source, report)
        n, s = scenes.ped_ids.size, scenes.sizes.size
        xy = np.zeros((n, pred_len, 2), dtype=np.float32)
        sig = np.zeros((n, pred_len, 2), dtype=np.float32)
        rho = np.zeros((n, pred_len), dtype=np.float32)
        att_parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        draws = np.zeros((n_samples, n, pred_len, 2), dtype=np.float32)
        probability = np.full((n_samples, n), 1.0 / max(n_samples, 1), dtype=np.float64)
        generator = torch.Generator(device=self.device).manual_seed(0)  # the same draws on every call
        starts = scenes.starts
        # the model's input filter for hand-clicked tracks (predictor.model.denoise)
        observed = denoise_observed(scenes.positions, starts, self.model.config.denoise_last)
        for a, b in _chunks(scenes.sizes):
            rows = np.arange(starts[a], starts[b])
            pairs = PairIndex.from_sizes(scenes.sizes[a:b]).to(self.device)
            obs = torch.from_numpy(np.ascontiguousarray(observed[rows])).to(self.device)
            result, gaussian, _ = rollout_with_gaussians(self.model, obs, pairs, self.scorer, obs_len, pred_len, dt)
            means = result.predictions
            if self.separation.on:
                means = separate(means, pairs, float(self.separation.distance), int(self.separation.iterations))
            xy[rows] = means.cpu().numpy()
            sig[rows] = gaussian.sigma.cpu().numpy()
            rho[rows] = gaussian.rho.cpu().numpy()
            if n_samples and heads:
                with torch.no_grad():
                    traj, prob = hypotheses(self.model, result.encoding, pred_len).ranked()
                draws[:, rows], probability[:, rows] = traj[:n_samples].cpu().numpy(), prob[:n_samples].cpu().numpy()
            elif n_samples:
                draws[:, rows] = sample_rollouts(self.model, obs, pairs, self.scorer, n_samples, generator, obs_len,
                                                 pred_len, dt).cpu().numpy()
            if result.attention is not None:
                i, j = pairs.i.cpu().numpy() + starts[a], pairs.j.cpu().numpy() + starts[a]
                att_parts.append((i, j, result.attention[obs_len - 1].cpu().numpy()))
        scene_of_row = np.repeat(np.arange(s), scenes.sizes)
        frame = scenes.end_frames[scene_of_row]
        step = np.arange(1, pred_len + 1)
        predictions = pd.DataFrame({
            "frame": np.repeat(frame, pred_len), "ped": np.repeat(scenes.ped_ids, pred_len),
            "step": np.tile(step, n), "x": xy[..., 0].reshape(-1).astype(np.float64),
            "y": xy[..., 1].reshape(-1).astype(np.float64), "sigma_x": sig[..., 0].reshape(-1).astype(np.float64),
            "sigma_y": sig[..., 1].reshape(-1).astype(np.float64), "rho": rho.reshape(-1).astype(np.float64)},
            columns=list(PREDICTION_COLUMNS))
        if att_parts:
            i, j, w = (np.concatenate(x) for x in zip(*att_parts))
            attention = pd.DataFrame({"frame": frame[i], "ped": scenes.ped_ids[i], "neighbor": scenes.ped_ids[j],
                                      "weight": w.astype(np.float64)}, columns=list(ATTENTION_COLUMNS))
        else:
            attention = pd.DataFrame({c: pd.Series(dtype=np.int64 if c != "weight" else np.float64)
                                      for c in ATTENTION_COLUMNS})
        samples = None
        if n_samples:
            samples = pd.DataFrame({
                "frame": np.tile(np.repeat(frame, pred_len), n_samples),
                "ped": np.tile(np.repeat(scenes.ped_ids, pred_len), n_samples),
                "sample": np.repeat(np.arange(n_samples), n * pred_len),
                "probability": np.repeat(probability.reshape(-1), pred_len),
                "step": np.tile(step, n * n_samples), "x": draws[..., 0].reshape(-1).astype(np.float64),
                "y": draws[..., 1].reshape(-1).astype(np.float64)}, columns=list(SAMPLE_COLUMNS))
        report.update({"source": source, "fusion": self.model.config.fusion, "dt": dt,
                       "separation_m": float(self.separation.distance),
                       "attention_rows": int(len(attention)), "n_samples": int(n_samples),
                       "samples": None if not n_samples else ("hypotheses" if heads else "gaussian")})
        return PredictionResult(predictions, attention, scenes, table, report, samples)


def _chunks(sizes: np.ndarray) -> list[tuple[int, int]]:
    """Consecutive scene ranges [a, b) of at most BATCH_SCENES scenes and MAX_PAIRS padded pairs."""
    out, a = [], 0
    biggest = 0
    for b, size in enumerate(sizes.tolist()):
        biggest = max(biggest, size)
        if b > a and ((b - a + 1) > BATCH_SCENES or (b - a + 1) * biggest**2 > MAX_PAIRS):
            out.append((a, b))
            a, biggest = b, size
    if sizes.size:
        out.append((a, int(sizes.size)))
    return out


def _log_coverage(source: str, report: dict) -> None:
    """Say what is predicted and list every track that is not (never a silent drop)."""
    logger.info("%s: %d pedestrian trajectories predicted in %d scenes (%s, %d observed frames)", source,
                report["predicted"], report["scenes"], report["mode"], report["obs_len"])
    if report.get("pedestrians_not_at_last_frame"):
        logger.info("%s: %d pedestrians are not present at the last frame %d (not predicted)", source,
                    report["pedestrians_not_at_last_frame"], report["last_frame"])
    short = report["too_short"]
    if short:
        named = ", ".join(f"ped {t['ped']} (frames {t['first_frame']}-{t['last_frame']}, {t['frames']} frames)"
                          for t in short[:SHORT_TRACKS_LOGGED])
        more = f" and {len(short) - SHORT_TRACKS_LOGGED} more" if len(short) > SHORT_TRACKS_LOGGED else ""
        logger.warning("%s: %d tracks have fewer than %d observed frames and are not predicted: %s%s", source,
                       len(short), report["obs_len"], named, more)
