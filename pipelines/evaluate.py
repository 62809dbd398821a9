"""Evaluate a trained stage 2 checkpoint on your own trajectory files (or an ETH/UCY fold's test/val split).

``python -m pipelines.evaluate checkpoint=PATH data=files data.dir=DIR [scorer.path=...] [data.*=...]``
writes ``metrics.json`` (stage 2's schema, baselines on the same windows; ``eval.per_type=false`` skips the
TrajNet++ categories, 0.1 s a pedestrian for files no cache holds) and ``data_report.json``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from attention_rl.artifacts import seed_everything
from attention_rl.checks import one_of, require, require_int, require_keys, seed_value
from attention_rl.scorer import code_revision
from pipelines.cli import hydra_task, run_command
from pipelines.config import ConfigError, build, config_errors, set_threads
from pipelines.schema import register
from pipelines.settings import eval_settings
from predictor.data.eth_ucy import DataConfig, WindowSet, load_split, scored_split
from predictor.data.own_files import FilesConfig, load_dir
from predictor.stage import with_data_root
from predictor.training.checkpoint import load_checkpoint
from predictor.training.run_record import json_ready, write_json
from predictor.use.api import resolve_checkpoint, scorer_for
from predictor.use.evaluate import evaluate_checkpoint

log = logging.getLogger("evaluate")

DATA_KINDS = ("files", "eth_ucy")
# eval.split=val (data=eth_ucy) scores the fold's validation split, the one that chose the checkpoint, so a
# choice between models never looks at the test scene
EVAL_SPLITS = ("test", "val")


def load_windows(cfg: DictConfig) -> tuple[WindowSet, str, str, str]:
    """The windows to score, their fold label, the data kind and the split scored (test | val)."""
    with config_errors(ValueError):
        kind = one_of(cfg.data.get("name"), DATA_KINDS, "data.name")
        split = one_of(cfg.eval.get("split", "test"), EVAL_SPLITS, "eval.split")
        require(kind == "eth_ucy" or split == "test",
                "eval.split=val needs data=eth_ucy (your own files have no validation split)")
    if kind == "files":
        files = build(FilesConfig, cfg.data, "data", ignore=("name",))
        try:
            windows = load_dir(files)
        except (FileNotFoundError, ValueError) as error:
            raise ConfigError(str(error)) from error
        return windows, Path(files.dir).expanduser().resolve().name, kind, "test"
    with config_errors(ValueError):
        data = with_data_root(build(DataConfig, cfg.data, "data", ignore=("name",)))
    return load_split(data, split), data.fold, kind, scored_split(data.fold, split)


def run(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Score the checkpoint on the configured data; returns what metrics.json holds."""
    started = time.perf_counter()
    with config_errors(ValueError):
        seed = seed_value(cfg.seed)
        counts = {key: getattr(cfg.eval, key) for key in ("n_samples", "batch_windows", "max_pairs")}
        require_keys(require_int, counts, "eval")
    seed_everything(seed)
    set_threads(cfg.eval.num_threads)
    with config_errors(FileNotFoundError):
        checkpoint_path = resolve_checkpoint(cfg.checkpoint)
    model, checkpoint = load_checkpoint(checkpoint_path, cfg.eval.device)
    with config_errors(FileNotFoundError, key="scorer.path"):
        scorer = scorer_for(checkpoint, model, cfg.scorer.path, bool(cfg.scorer.check_fingerprint),
                            source=str(checkpoint_path))
    rules = eval_settings(cfg.eval)
    windows, fold, kind, split = load_windows(cfg)
    (run_dir / "data_report.json").write_text(json.dumps(json_ready(windows.report), indent=2, default=str))
    if len(windows) == 0:
        raise ConfigError(f"no evaluation window in the data ({kind}): a window needs "
                          f"{windows.obs_len + windows.pred_len} consecutive frames of at least "
                          f"{cfg.data.get('min_peds', 2)} pedestrians; see {run_dir / 'data_report.json'}")
    record = evaluate_checkpoint(
        model, checkpoint, checkpoint_path, scorer, windows, fold, kind,
        data_root=cfg.data.get("root") if kind == "eth_ucy" else None,
        eth_version=cfg.data.get("eth_version", "sgan"), n_samples=int(cfg.eval.n_samples),
        seed=int(seed), batch_windows=int(cfg.eval.batch_windows), max_pairs=int(cfg.eval.max_pairs),
        device=cfg.eval.device, **rules) | {
        "data_dir": str(cfg.data.get("dir")) if kind == "files" else None, "test_split": split,
        "wall_seconds": time.perf_counter() - started, "code_revision": code_revision(),
        "config": OmegaConf.to_container(cfg, resolve=True)}
    write_json(run_dir / "metrics.json", record)
    base = record["baselines"]
    log.info("%s on %s (%d windows, %d trajectories): ADE %.3f m, FDE %.3f m (constant velocity %.3f / %.3f, "
             "linear %.3f / %.3f); written to %s", checkpoint_path,
             fold if split == "test" else f"{fold} (val split)", record["n_windows"],
             record["n_trajectories"], record["ade"], record["fde"], base["constant_velocity"]["ade"],
             base["constant_velocity"]["fde"], base["linear"]["ade"], base["linear"]["fde"],
             run_dir / "metrics.json")
    return record


register("evaluate")  # the config groups' schemas, before Hydra composes


@hydra.main(config_path="../conf", config_name="evaluate", version_base="1.3")
@hydra_task
def main(cfg: DictConfig) -> float:
    """One evaluation in Hydra's run directory; returns its ADE."""
    return float(run(cfg, Path(HydraConfig.get().runtime.output_dir))["ade"])


if __name__ == "__main__":
    run_command(main)
