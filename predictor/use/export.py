"""Turn a finished stage 2 run into a light, shippable model (``predictor/assets/<name>.pt``).

A training checkpoint also carries the optimizer, scheduler and RNG state that only resuming needs
(about half its size). The exported file keeps what ``predictor.training.checkpoint.load_checkpoint`` and the
scorer fingerprint check read, and sits beside the run's ``metrics.json`` and Hydra config, so that
each shipped model says how it was made and what it scores.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from attention_rl.artifacts import atomic_torch_save
from predictor.training.checkpoint import load_checkpoint

# Fields of a training checkpoint that a shipped model keeps; the rest only serves resume=true.
KEPT_FIELDS = ("format_version", "model_config", "train_config", "model", "epoch", "history", "best_val_ade",
               "scorer_fingerprint", "scorer_source", "scorer_network")  # the last: a fine-tuned scorer's shape


def run_files(run_dir: str | os.PathLike) -> dict[str, Path]:
    """The files of a finished stage 2 run that an export needs, or a clear error naming the missing one."""
    run_dir = Path(run_dir)
    files = {"checkpoint": run_dir / "checkpoints" / "best.pt", "metrics": run_dir / "metrics.json",
             "config": run_dir / ".hydra" / "config.yaml", "overrides": run_dir / ".hydra" / "overrides.yaml"}
    missing = [str(path) for path in files.values() if not path.is_file()]
    if missing:
        raise FileNotFoundError(f"{run_dir}: not a finished stage 2 run directory (missing {missing})")
    return files


def export_model(run_dir: str | os.PathLike, out_dir: str | os.PathLike, name: str) -> dict[str, Path]:
    """Write ``<name>.pt`` (slim checkpoint), ``<name>.metrics.json`` and ``<name>.config.yaml`` (with the
    command-line overrides that made it) into out_dir; returns their paths."""
    if not name or any(sep in name for sep in ("/", "\\")) or name.startswith("."):
        raise ValueError(f"name={name!r} must be a plain file stem")
    files = run_files(run_dir)
    _, checkpoint = load_checkpoint(files["checkpoint"])  # refuses a broken or foreign file first
    slim: dict[str, Any] = {key: checkpoint[key] for key in KEPT_FIELDS if key in checkpoint}
    metrics = json.loads(files["metrics"].read_text())
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = {"checkpoint": out_dir / f"{name}.pt", "metrics": out_dir / f"{name}.metrics.json",
               "config": out_dir / f"{name}.config.yaml"}
    atomic_torch_save(slim, written["checkpoint"])
    written["metrics"].write_text(json.dumps(metrics, indent=2))
    overrides = files["overrides"].read_text()
    header = ("# Hydra config of the run that made this model. Its command line was\n"
              "#   python -m pipelines.stage2_predict " + " ".join(
                  line[2:].strip() for line in overrides.splitlines() if line.startswith("- ")) + "\n")
    fingerprint = checkpoint.get("scorer_fingerprint")
    if fingerprint is not None:  # scorer.path=null above meant the default scorer of the day: name it
        from predictor.use.api import REPO_ROOT, shipped_scorer
        scorer_file = shipped_scorer(fingerprint)
        shown = scorer_file.relative_to(REPO_ROOT) if scorer_file.is_relative_to(REPO_ROOT) else scorer_file
        header += f"# scorer fingerprint {fingerprint} (shipped as {shown} when exported)\n"
    written["config"].write_text(header + files["config"].read_text())
    return written


