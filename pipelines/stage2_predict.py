"""Stage 2: train the (Attention-)Social-LSTM on one ETH/UCY fold and evaluate it by ADE/FDE.

``python -m pipelines.stage2_predict [data.fold=hotel] [predictor.fusion=none|embed|weighted]
[predictor=constant_velocity|linear] [data=synthetic] [preset=quick] [seed=1] [resume=true]``

The run directory receives ``metrics.json`` (the schema that ``pipelines.report`` reads), ``metrics.csv``
(one row per epoch), ``checkpoints/{last,best}.pt``, TensorBoard logs (``tb/``), ``data_report.json``
(every file's counts of rows, split and dropped tracks, windows), the paper's four training curves and
trajectory plots with the attention given to each neighbour.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from pipelines.cli import hydra_task, run_command
from pipelines.schema import register
from pipelines.config import ConfigError, build, code_revision, repo_root, require_positive, seed_everything
from predictor.data import ALL_SCENES, DataConfig, WindowSet, load_split
from predictor.evaluation import BASELINES, evaluation_record, model_metrics
from predictor.plotting import plot_curves, plot_trajectories

log = logging.getLogger("stage2")

PREDICTORS = ("social_lstm", "constant_velocity", "linear")


def default_scorer_path() -> Path:
    """The scorer trained by stage 1 that ships with the project."""
    return repo_root() / "attention_rl" / "assets" / "scorer.pt"


@dataclasses.dataclass
class Stage2Settings:
    seed: int
    resume: bool
    predictor: str
    data_name: str
    data: DataConfig
    synthetic: Any
    model: Any
    train: Any
    scorer_path: Path | None
    n_samples: int
    plots: bool
    trajectory_plots: int
    recipe: str = "paper"
    scorer_kind: str = "trained"  # trained | random | distance (attention_rl.scorer.build_scorer)
    scorer_seed: int = 0
    scorer_temperature: float = 1.0
    scorer_nearest_k: int | None = None  # attend to the k nearest neighbours only (None: all)

    def build_scorer(self) -> Any:
        """The scorer of this run (None for fusion=none)."""
        if self.model is None or not self.model.uses_attention:
            return None
        from attention_rl.scorer import build_scorer

        return build_scorer(self.scorer_kind, self.scorer_path, self.scorer_seed, self.scorer_temperature,
                            nearest_k=self.scorer_nearest_k)

    @property
    def scorer_label(self) -> str | None:
        """What the results call this run's scorer: ``default`` (the shipped file), a file's path,
        ``random`` or ``distance``, with ``+nearest<k>`` when limited to the k nearest neighbours; None
        without attention."""
        if self.model is None or not self.model.uses_attention:
            return None
        if self.scorer_kind != "trained":
            label = self.scorer_kind
        elif self.scorer_path is not None and self.scorer_path.resolve() == default_scorer_path().resolve():
            label = "default"
        else:
            label = str(self.scorer_path)
        from attention_rl.scorer import limited_label

        return limited_label(label, self.scorer_nearest_k)


def settings_from_config(cfg: DictConfig) -> Stage2Settings:
    """Validate every group before any work starts; errors name the key."""
    seed = cfg.seed
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
    data_name = cfg.data.get("name")
    if data_name not in ("eth_ucy", "synthetic"):
        raise ConfigError(f"data.name must be 'eth_ucy' or 'synthetic', got {data_name!r}")
    synthetic = None
    if data_name == "synthetic":
        from predictor.synthetic import SyntheticConfig

        synthetic = build(SyntheticConfig, cfg.data.synthetic, "data.synthetic")
    data = build(DataConfig, cfg.data, "data", ignore=("name", "synthetic"))
    if data_name == "eth_ucy":
        from predictor.data import resolve_data_root

        try:
            data = dataclasses.replace(data, root=str(resolve_data_root(data.root)))
        except FileNotFoundError as error:
            raise ConfigError(f"data.root: {error}") from error
    name = cfg.predictor.get("name")
    if name not in PREDICTORS:
        raise ConfigError(f"predictor.name must be one of {list(PREDICTORS)}, got {name!r}")
    model = train = None
    scorer_path = None
    if name == "social_lstm":
        from predictor.model import ModelConfig
        from predictor.train import TrainConfig

        model = build(ModelConfig, cfg.predictor, "predictor", ignore=("name",))
        train = build(TrainConfig, dict(cfg.train) | {"seed": seed}, "train")
    from attention_rl.scorer import SCORER_KINDS

    kind = cfg.scorer.get("kind", "trained")
    if kind not in SCORER_KINDS:
        raise ConfigError(f"scorer.kind must be one of {list(SCORER_KINDS)}, got {kind!r}")
    scorer_seed = cfg.scorer.get("seed", 0)
    if isinstance(scorer_seed, bool) or not isinstance(scorer_seed, int) or scorer_seed < 0:
        raise ConfigError(f"scorer.seed must be a non-negative int, got {scorer_seed!r}")
    temperature = cfg.scorer.get("temperature", 1.0)
    if isinstance(temperature, bool) or not isinstance(temperature, (int, float)) or not temperature > 0:
        raise ConfigError(f"scorer.temperature must be a number > 0 (metres), got {temperature!r}")
    from attention_rl.scorer import check_nearest_k

    try:
        nearest_k = check_nearest_k(cfg.scorer.get("nearest_k"))
    except ValueError as error:
        raise ConfigError(str(error)) from None
    if name == "social_lstm":
        if model.uses_attention and kind == "trained":
            scorer_path = Path(cfg.scorer.path) if cfg.scorer.path else default_scorer_path()
            if not scorer_path.is_file():
                raise ConfigError(f"scorer.path: no scorer file at {scorer_path} (train one with "
                                  f"`python -m pipelines.stage1_rl` and pass scorer.path=<run dir>/scorer.pt)")
    recipe = cfg.get("recipe_name", "paper")
    if not isinstance(recipe, str) or not recipe:
        raise ConfigError(f"recipe_name must be a non-empty string (set by conf/recipe/), got {recipe!r}")
    require_positive({"n_samples": cfg.eval.n_samples}, "eval")
    if int(cfg.eval.trajectory_plots) < 0:
        raise ConfigError(f"eval.trajectory_plots must be >= 0, got {cfg.eval.trajectory_plots}")
    return Stage2Settings(seed=seed, resume=bool(cfg.resume), predictor=name, data_name=data_name, data=data,
                          synthetic=synthetic, model=model, train=train, scorer_path=scorer_path,
                          n_samples=int(cfg.eval.n_samples), plots=bool(cfg.eval.plots),
                          trajectory_plots=int(cfg.eval.trajectory_plots), recipe=recipe, scorer_kind=kind,
                          scorer_seed=scorer_seed, scorer_temperature=float(temperature),
                          scorer_nearest_k=nearest_k)


def prepare_data(settings: Stage2Settings) -> dict[str, WindowSet]:
    """Train/val/test windows of the fold (synthetic recordings are generated on first use)."""
    data = settings.data
    if settings.data_name == "synthetic":
        from predictor.synthetic import make_synthetic_dataset

        root = make_synthetic_dataset(data.root, settings.synthetic)
        data = dataclasses.replace(data, root=str(root))
    return {split: load_split(data, split) for split in ("train", "val", "test")}


def tensorboard_logger(run_dir: Path):
    """A callable for predictor.train.train that logs each epoch to TensorBoard and the console."""
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(log_dir=str(run_dir / "tb"))

    def emit(record: dict[str, Any]) -> None:
        epoch = record.get("epoch")
        if epoch is None:
            log.info("%s", record)
            return
        for key, value in record.items():
            if key != "epoch" and isinstance(value, (int, float)):
                writer.add_scalar(f"stage2/{key}", value, epoch)
        writer.flush()
        log.info("epoch %d: train loss %.4f  val loss %.4f  val ADE %.3f  val FDE %.3f  (%.1f s)", epoch,
                 record["train_loss"], record["val_loss"], record["val_ade"], record["val_fde"], record["seconds"])

    return emit, writer


def json_ready(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    return value


# Config keys that say where and how a run ran, not what it computes: a sweep re-run on another machine (another
# checkout path, thread count or device) still recognises its finished runs. The caches (data.cache_dir,
# train.attention_cache_dir) are keyed by their contents, so where they lie changes no result.
MACHINE_KEYS = ("resume", "train.progress_bar", "train.attention_cache_dir", "train.num_threads", "train.device",
                "eval.plots", "eval.trajectory_plots", "data.root", "data.cache_dir")


# Keys added to the job config after runs were recorded, with the value those runs had implicitly: at that
# value they are dropped before comparing, so a run recorded without the key is still recognised.
ADDED_KEYS = {"scorer.nearest_k": None}


def _result_config(config: dict[str, Any]) -> dict[str, Any]:
    """``config`` without :data:`MACHINE_KEYS`, and without :data:`ADDED_KEYS` at their implicit value."""
    out = json.loads(json.dumps(config))
    for key in (*MACHINE_KEYS, *ADDED_KEYS):
        *parents, leaf = key.split(".")
        node = out
        for name in parents:
            node = node.get(name) if isinstance(node, dict) else None
        if isinstance(node, dict) and (key in MACHINE_KEYS or node.get(leaf) == ADDED_KEYS[key]):
            node.pop(leaf, None)
    return out


def finished_record(run_dir: Path, cfg: DictConfig) -> dict[str, Any] | None:
    """The metrics.json of a run that already finished with this very config, else None: a re-run sweep
    (``resume=true``) skips it instead of training it again. A different config is refused, not mixed."""
    path = run_dir / "metrics.json"
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError:
        return None  # written atomically, so only a foreign file; the run is redone and overwrites it
    now = json.loads(json.dumps(json_ready(OmegaConf.to_container(cfg, resolve=True)), default=str))
    then = with_schema_defaults(dict(record.get("config") or {}), cfg)
    if _result_config(then) != _result_config(now):
        raise ConfigError(f"resume=true: {path} holds a finished run of another config; use another "
                          f"hydra.run.dir (or delete it to redo the run)")
    return record


def with_schema_defaults(saved: dict[str, Any], cfg: DictConfig) -> dict[str, Any]:
    """``saved`` (a run's recorded config) with the keys it lacks that ``cfg``'s schemas define, at the
    schema's default: a run recorded before a dataclass field entered the job config (``train.nll_weight``
    under recipe=paper, the synthetic data's simulation settings) ran with that field's default."""
    out = json.loads(json.dumps(saved))

    def fill(node: Any, record: dict[str, Any]) -> None:
        for key in node:
            child = node._get_node(key)
            if not isinstance(child, DictConfig) or not isinstance(record.get(key), dict):
                continue
            schema = OmegaConf.get_type(child)
            if dataclasses.is_dataclass(schema):
                defaults = json.loads(json.dumps(OmegaConf.to_container(OmegaConf.structured(schema))))
                for name, value in defaults.items():
                    record[key].setdefault(name, value)
            fill(child, record[key])

    fill(cfg, out)
    return out


def _device_name(settings: Stage2Settings) -> str:
    """Where the model ran: ``cpu`` or the CUDA device's name (the study records it per run)."""
    device = getattr(settings.train, "device", "cpu") if settings.train is not None else "cpu"
    if str(device).startswith("cuda"):
        import torch

        return f"{device} ({torch.cuda.get_device_name(torch.device(device))})"
    return str(device)


def _torch_threads() -> int:
    import torch

    return int(torch.get_num_threads())


def write_json(path: Path, record: dict[str, Any]) -> None:
    """Write atomically (temporary file, then rename): a killed run never leaves half a metrics.json."""
    from attention_rl.artifacts import atomic_write_text

    atomic_write_text(path, json.dumps(json_ready(record), indent=2, default=str))


def run(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The whole stage for one (fold, predictor, seed); returns what metrics.json holds."""
    settings = settings_from_config(cfg)
    if settings.resume:
        done = finished_record(run_dir, cfg)
        if done is not None:
            log.info("resume=true: %s already finished (ADE %.3f m); nothing to do", run_dir, done["ade"])
            return done
    seed_everything(settings.seed)
    started = time.perf_counter()
    sets = prepare_data(settings)
    (run_dir / "data_report.json").write_text(json.dumps(json_ready(
        {split: ws.report for split, ws in sets.items()}), indent=2, default=str))
    for split, ws in sets.items():
        log.info("%s: %d windows, %d trajectories", split, len(ws), ws.n_trajectories)
    test_set = sets["test"]
    record: dict[str, Any] = {"fold": settings.data.fold, "data": settings.data_name, "model": settings.predictor,
                              "fusion": None, "seed": settings.seed, "recipe": settings.recipe,
                              "study_cell": cfg.get("study_cell"),
                              # the all-scene model has no held-out scene: it is scored on the val parts
                              "test_split": "val" if settings.data.fold == ALL_SCENES else "test"}
    reference = evaluation_record(None, test_set)  # constant velocity, linear and the truth's Col-I
    base = reference["baselines"]

    if settings.predictor in BASELINES:
        result = base[settings.predictor]  # one pedestrian at a time: alone = with neighbours
        record |= {"ade": result["ade"], "fde": result["fde"], "ade_best_of_20": None, "fde_best_of_20": None,
                   "ade_alone": result["ade"], "fde_alone": result["fde"], "col_pred": result["col_pred"],
                   "n_windows": len(test_set), "n_trajectories": test_set.n_trajectories,
                   "per_file": result["per_file"]}
    else:
        from predictor.train import load_checkpoint, train

        scorer = settings.build_scorer()
        emit, writer = tensorboard_logger(run_dir)
        history = train(settings.model, settings.train, sets["train"], sets["val"], scorer, run_dir,
                        resume=settings.resume, logger=emit)
        writer.close()
        best = Path(run_dir) / settings.train.checkpoint_dir / "best.pt"
        model, ckpt = load_checkpoint(best)
        log.info("evaluating the best checkpoint (epoch %d) on %d test windows", ckpt["epoch"], len(test_set))
        record |= {"fusion": settings.model.fusion}
        record |= model_metrics(model, test_set, scorer, n_samples=settings.n_samples, seed=settings.seed,
                                batch_windows=settings.train.eval_batch_windows,
                                max_pairs=settings.train.eval_max_pairs)
        record |= {"best_epoch": int(ckpt["epoch"]), "epochs": len(history),
                   "scorer": settings.scorer_label,
                   "scorer_source": None if scorer is None else getattr(scorer, "source", None)}
        if settings.plots:
            plot_curves(history, run_dir / "training_curves.png")
            plot_trajectories(model, test_set, scorer, settings.trajectory_plots, run_dir / "trajectories")
    record |= {"baselines": base, "col_gt": reference["col_gt"], "wall_seconds": time.perf_counter() - started,
               "device": _device_name(settings), "torch_threads": _torch_threads(), "code_revision": code_revision(),
               "config": OmegaConf.to_container(cfg, resolve=True)}
    write_json(run_dir / "metrics.json", record)
    log.info("%s on fold %s: ADE %.3f m, FDE %.3f m (constant velocity %.3f / %.3f)", settings.predictor,
             settings.data.fold, record["ade"], record["fde"], base["constant_velocity"]["ade"],
             base["constant_velocity"]["fde"])
    return record


register("stage2")  # the config groups' schemas, before Hydra composes


@hydra.main(config_path="../conf", config_name="stage2", version_base="1.3")
@hydra_task
def main(cfg: DictConfig) -> float:
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    record = run(cfg, run_dir)
    return float(record["ade"])


if __name__ == "__main__":
    run_command(main)
