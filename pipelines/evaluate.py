"""Evaluate a trained stage 2 checkpoint on your own trajectory files (or an ETH/UCY fold's test or val split).

``python -m pipelines.evaluate checkpoint=PATH data=files data.dir=DIR [scorer.path=...]
[data.delimiter=comma] [data.frame_step=12] [data.frame_dt=1/30 data.resample_dt=0.4] [data.homography=H.txt]``

Writes ``metrics.json`` with stage 2's schema (``fold, model, fusion, seed, ade, fde, ade_best_of_20,
fde_best_of_20, n_windows, n_trajectories, per_file, per_type, baselines``; ``eval.per_type=false`` drops the
TrajNet++ categories, which take about 0.1 s a pedestrian for files no cache holds) and ``data_report.json``
(every file's rows, tracks split, too short, windows) to the run directory. ``*.ndjson`` files are TrajNet++'s. ``fold`` is the data folder's name for
``data=files``. The constant-velocity and linear baselines are scored on exactly the same windows.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from pipelines.cli import hydra_task, run_command
from pipelines.config import ConfigError, build, code_revision, require_int, seed_everything, set_threads
from pipelines.schema import register
from pipelines.settings import best_of_rule, per_type_settings, sampled_cv_spreads, separation_settings
from predictor.data.eth_ucy import (
    ALL_SCENES,
    DataConfig,
    WindowSet,
    load_split,
    resolve_data_root,
    scored_split,
)
from predictor.data.own_files import FilesConfig, load_dir
from predictor.evaluation.baselines import fit_sampled_cv
from predictor.evaluation.record import SAMPLED_CV_SEED
from predictor.training.checkpoint import load_checkpoint
from predictor.training.run_record import json_ready, write_json
from predictor.use.api import resolve_checkpoint, scorer_for
from predictor.use.evaluate import checkpoint_record

log = logging.getLogger("evaluate")

DATA_KINDS = ("files", "eth_ucy")
EVAL_SPLITS = ("test", "val")  # eval.split with data=eth_ucy: val scores the fold's validation split, the one that
#                                chose the checkpoint, so a choice between models never looks at the test scene


def load_windows(cfg: DictConfig) -> tuple[WindowSet, str, str, str]:
    """The windows to score, their fold label, the data kind and the split scored (test | val)."""
    kind = cfg.data.get("name")
    if kind not in DATA_KINDS:
        raise ConfigError(f"data.name must be one of {list(DATA_KINDS)}, got {kind!r}")
    split = cfg.eval.get("split", "test")
    if split not in EVAL_SPLITS:
        raise ConfigError(f"eval.split must be one of {list(EVAL_SPLITS)}, got {split!r}")
    if kind == "files" and split != "test":
        raise ConfigError("eval.split=val needs data=eth_ucy (your own files have no validation split)")
    if kind == "files":
        files = build(FilesConfig, cfg.data, "data", ignore=("name",))
        try:
            windows = load_dir(files)
        except (FileNotFoundError, ValueError) as error:
            raise ConfigError(str(error)) from error
        return windows, Path(files.dir).expanduser().resolve().name, kind, "test"
    data = build(DataConfig, cfg.data, "data", ignore=("name",))
    try:
        data = dataclasses.replace(data, root=str(resolve_data_root(data.root)))
    except FileNotFoundError as error:
        raise ConfigError(f"data.root: {error}") from error
    return load_split(data, split), data.fold, kind, scored_split(data.fold, split)


def training_windows(cfg: DictConfig, fold: str) -> WindowSet:
    """The training split of an ETH/UCY fold (the shipped copy unless data.root says otherwise)."""
    root = cfg.data.get("root") if cfg.data.get("name") == "eth_ucy" else None
    return load_split(DataConfig(fold=fold, root=str(resolve_data_root(root))), "train")


def run(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Score the checkpoint on the configured data; returns what metrics.json holds."""
    started = time.perf_counter()
    seed_everything(cfg.seed)
    require_int({"n_samples": cfg.eval.n_samples, "batch_windows": cfg.eval.batch_windows,
                 "max_pairs": cfg.eval.max_pairs}, "eval")
    set_threads(cfg.eval.num_threads)
    try:
        checkpoint_path = resolve_checkpoint(cfg.checkpoint)
    except FileNotFoundError as error:
        raise ConfigError(str(error)) from error
    model, checkpoint = load_checkpoint(checkpoint_path, cfg.eval.device)
    try:
        scorer = scorer_for(checkpoint, model, cfg.scorer.path, bool(cfg.scorer.check_fingerprint),
                            source=str(checkpoint_path))
    except FileNotFoundError as error:
        raise ConfigError(f"scorer.path: {error}") from error
    best_of, spreads, per_type = best_of_rule(cfg.eval), sampled_cv_spreads(cfg.eval), per_type_settings(cfg.eval)
    separation = separation_settings(cfg.eval, "eval.separation")
    windows, fold, kind, split = load_windows(cfg)
    (run_dir / "data_report.json").write_text(json.dumps(json_ready(windows.report), indent=2, default=str))
    if len(windows) == 0:
        raise ConfigError(f"no evaluation window in the data ({kind}): a window needs "
                          f"{windows.obs_len + windows.pred_len} consecutive frames of at least "
                          f"{cfg.data.get('min_peds', 2)} pedestrians; see {run_dir / 'data_report.json'}")
    spreads_from = ("config" if spreads is not None
                    else "train split" if kind == "eth_ucy" else "all scenes' train split")
    if spreads is None:  # chosen on training windows: the fold's, or for your own files every ETH/UCY scene's
        train = training_windows(cfg, fold if kind == "eth_ucy" else ALL_SCENES)
        spreads = fit_sampled_cv(train.observed(), train.future(), int(cfg.eval.n_samples), SAMPLED_CV_SEED)
    record: dict[str, Any] = {"fold": fold, "data": kind} | checkpoint_record(
        model, checkpoint, checkpoint_path, scorer, windows, n_samples=int(cfg.eval.n_samples), seed=int(cfg.seed),
        batch_windows=int(cfg.eval.batch_windows), max_pairs=int(cfg.eval.max_pairs), device=cfg.eval.device,
        best_of=best_of, sampled_cv=spreads, categories=per_type.categorise(windows) if per_type else None,
        separation=separation) | {
        "data_dir": str(cfg.data.get("dir")) if kind == "files" else None,
        "test_split": split,
        "wall_seconds": time.perf_counter() - started, "code_revision": code_revision(),
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    record["baselines"]["sampled_constant_velocity"]["spreads_from"] = spreads_from  # as stage 2 runs record it
    write_json(run_dir / "metrics.json", record)
    base = record["baselines"]
    log.info("%s on %s (%d windows, %d trajectories): ADE %.3f m, FDE %.3f m (constant velocity %.3f / %.3f, "
             "linear %.3f / %.3f); written to %s", checkpoint_path,
             fold if split == "test" else f"{fold} (val split)", record["n_windows"],
             record["n_trajectories"], record["ade"], record["fde"], base["constant_velocity"]["ade"],
             base["constant_velocity"]["fde"], base["linear"]["ade"], base["linear"]["fde"], run_dir / "metrics.json")
    return record


register("evaluate")  # the config groups' schemas, before Hydra composes


@hydra.main(config_path="../conf", config_name="evaluate", version_base="1.3")
@hydra_task
def main(cfg: DictConfig) -> float:
    """One evaluation in Hydra's run directory; returns its ADE."""
    return float(run(cfg, Path(HydraConfig.get().runtime.output_dir))["ade"])


if __name__ == "__main__":
    run_command(main)
