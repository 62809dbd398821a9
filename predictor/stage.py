"""Stage 2 for one (fold, predictor, seed): the fold's windows, training, evaluation and the run's files."""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path
from typing import Any

import torch

from attention_rl.artifacts import atomic_torch_save, seed_everything
from attention_rl.checks import build, flag, one_of, require, require_keys, require_positive, seed_value
from attention_rl.features import check_nearest_k
from attention_rl.scorer import SCORER_KINDS, SHIPPED_SCORER, build_scorer, code_revision, limited_label
from predictor.data.eth_ucy import DataConfig, WindowSet, load_split, resolve_data_root, scored_split
from predictor.data.synthetic import SyntheticConfig, make_synthetic_dataset
from predictor.evaluation.baselines import fit_sampled_cv
from predictor.evaluation.categories import CategoryRules, PerTypeSettings
from predictor.evaluation.record import (
    BASELINES,
    SAMPLED_CV_SEED,
    evaluation_record,
    model_metrics,
    with_type_baselines,
)
from predictor.evaluation.samples import BEST_OF
from predictor.evaluation.separation import SeparationSettings
from predictor.model.network import ModelConfig
from predictor.training.attention_cache import scorer_fingerprint
from predictor.training.checkpoint import CheckpointError, load_checkpoint
from predictor.training.config import TrainConfig
from predictor.training.loop import train
from predictor.training.modes import ModesConfig, fit_modes
from predictor.training.run_record import json_ready, write_json
from predictor.use.plotting import plot_curves, plot_trajectories

log = logging.getLogger("stage2")

HEAD_FIELDS = ("modes", "mode_steps", "mode_hidden", "mode_scale")  # ModelConfig's multimodal head (modes.k)
DEFAULT_SCORER = SHIPPED_SCORER  # what a run of fusion embed or weighted uses unless scorer.path says otherwise
PREDICTORS = ("social_lstm", "constant_velocity", "linear")


@dataclasses.dataclass
class Stage2Settings:
    """One stage 2 run, validated (:func:`stage2_settings` builds it from the job config)."""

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
    best_of: str = "pedestrian"  # best-of-K rule (predictor.evaluation.samples.BEST_OF)
    sampled_cv: tuple[float, float] | None = None  # sampled CV's spreads; None: chosen on the training windows
    modes: ModesConfig = dataclasses.field(default_factory=ModesConfig)  # the multimodal head (k=0: none)
    per_type: PerTypeSettings | None = None  # TrajNet++ categories of the test pedestrians (None: no per_type)
    separation: SeparationSettings = dataclasses.field(default_factory=SeparationSettings)  # eval.separation

    def build_scorer(self) -> Any:
        """The scorer of this run (None for fusion=none)."""
        if self.model is None or not self.model.uses_attention:
            return None
        return build_scorer(self.scorer_kind, self.scorer_path, self.scorer_seed, self.scorer_temperature,
                            nearest_k=self.scorer_nearest_k)

    @property
    def scorer_label(self) -> str | None:
        """What the results call this run's scorer (``default``, a path, ``random``, ``distance``)."""
        if self.model is None or not self.model.uses_attention:
            return None
        if self.scorer_kind != "trained":
            label = self.scorer_kind
        elif self.scorer_path is not None and self.scorer_path.resolve() == DEFAULT_SCORER.resolve():
            label = "default"
        else:
            label = str(self.scorer_path)
        return limited_label(label, self.scorer_nearest_k)


def stage2_settings(cfg: Any) -> Stage2Settings:
    """Stage 2's job config (conf/stage2.yaml) as settings; a bad value raises ValueError naming its key."""
    seed = seed_value(cfg.seed)
    data_name = cfg.data.get("name")
    require(data_name in ("eth_ucy", "synthetic"),
            f"data.name must be 'eth_ucy' or 'synthetic', got {data_name!r}")
    synthetic = None
    if data_name == "synthetic":
        synthetic = build(SyntheticConfig, cfg.data.synthetic, "data.synthetic")
    data = build(DataConfig, cfg.data, "data", ignore=("name", "synthetic"))
    if data_name == "eth_ucy":
        data = with_data_root(data)
    name = one_of(cfg.predictor.get("name"), PREDICTORS, "predictor.name")
    model = train = scorer_path = None
    if name == "social_lstm":
        model = build(ModelConfig, cfg.predictor, "predictor", ignore=("name",))
        train = build(TrainConfig, dict(cfg.train) | {"seed": seed}, "train")
    kind = one_of(cfg.scorer.get("kind", "trained"), SCORER_KINDS, "scorer.kind")
    scorer_seed = seed_value(cfg.scorer.get("seed", 0), "scorer.seed")
    temperature = cfg.scorer.get("temperature", 1.0)
    require(not isinstance(temperature, bool) and isinstance(temperature, (int, float)) and temperature > 0,
            f"scorer.temperature must be a number > 0 (metres), got {temperature!r}")
    nearest_k = check_nearest_k(cfg.scorer.get("nearest_k"))
    if name == "social_lstm":
        require(kind != "distance" or (model.fusion != "crowd" and not model.finetune_scorer),
                f"scorer.kind=distance has no network: predictor.fusion=crowd and "
                f"predictor.finetune_scorer=true need scorer.kind=trained or random "
                f"(got fusion={model.fusion!r}, finetune_scorer={model.finetune_scorer})")
        if model.uses_attention and kind == "trained":
            scorer_path = Path(cfg.scorer.path) if cfg.scorer.path else DEFAULT_SCORER
            require(scorer_path.is_file(),
                    f"scorer.path: no scorer file at {scorer_path} (train one with "
                    f"`python -m pipelines.stage1_rl` and pass scorer.path=<run dir>/scorer.pt)")
    recipe = cfg.get("recipe_name", "paper")
    require(isinstance(recipe, str) and recipe,
            f"recipe_name must be a non-empty string (set by conf/recipe/), got {recipe!r}")
    n_samples = cfg.eval.n_samples
    require_keys(require_positive, {"n_samples": n_samples}, "eval")
    plots = cfg.eval.trajectory_plots
    require(int(plots) >= 0, f"eval.trajectory_plots must be >= 0, got {plots}")
    modes = build(ModesConfig, dict(cfg.get("modes") or {}) | {"seed": seed}, "modes")
    if modes.from_checkpoint is not None:
        require(modes.k, "modes.from_checkpoint needs modes.k >= 2 (the head it fits)")
        require(Path(modes.from_checkpoint).is_file(),
                f"modes.from_checkpoint: no checkpoint at {modes.from_checkpoint}")
    if modes.k and name == "social_lstm":
        require(model.frame == "local",
                "modes.k > 0 needs the `improved` Social-LSTM (recipe=improved); set modes.k=0")
        require(int(n_samples) <= modes.k, f"eval.n_samples={n_samples} > modes.k={modes.k}: the samples of "
                                           f"a model with a multimodal head are its hypotheses")
    return Stage2Settings(seed=seed, resume=bool(cfg.resume), predictor=name, data_name=data_name, data=data,
                          synthetic=synthetic, model=model, train=train, scorer_path=scorer_path,
                          n_samples=int(n_samples), plots=bool(cfg.eval.plots),
                          trajectory_plots=int(plots), recipe=recipe, scorer_kind=kind,
                          scorer_seed=scorer_seed, scorer_temperature=float(temperature),
                          scorer_nearest_k=nearest_k, modes=modes, **eval_settings(cfg.eval))


def with_data_root(data: DataConfig) -> DataConfig:
    """``data`` with its ETH/UCY folder found (data.root, else $ETH_UCY_ROOT, else the shipped copy)."""
    try:
        return dataclasses.replace(data, root=str(resolve_data_root(data.root)))
    except FileNotFoundError as error:
        raise ValueError(f"data.root: {error}") from error


def eval_settings(node: Any) -> dict[str, Any]:
    """The ``eval`` node's scoring rules as Stage2Settings' fields (``pipelines.evaluate`` reads them too)."""
    best_of = one_of(node.get("best_of", "pedestrian"), BEST_OF, "eval.best_of")
    spreads = node.get("sampled_cv") or {}
    values = [spreads.get("heading_std_deg"), spreads.get("speed_log_std")]
    for key, value in zip(("heading_std_deg", "speed_log_std"), values):
        number = not isinstance(value, bool) and isinstance(value, (int, float)) and value >= 0
        require(values == [None, None] or number, f"eval.sampled_cv.{key} must be a number >= 0 (or both "
                                                  f"null: chosen on training windows), got {value!r}")
    per_type = None
    if flag(node.get("per_type", False), "eval.per_type"):
        rules = build(CategoryRules, dict(node.get("categories") or {}), "eval.categories")
        workers = node.get("category_workers", 1)
        require(not isinstance(workers, bool) and isinstance(workers, int) and workers >= 1,
                f"eval.category_workers must be an integer >= 1, got {workers!r}")
        per_type = PerTypeSettings(rules, workers, node.get("category_cache_dir"))
    return {"best_of": best_of, "sampled_cv": None if values == [None, None] else tuple(map(float, values)),
            "per_type": per_type, "separation": separation_settings(node, "eval.separation")}


def separation_settings(node: Any, key: str) -> SeparationSettings:
    """``node.separation`` (``key`` is its full name in errors), checked; off when absent."""
    values = node.get("separation")
    return SeparationSettings() if values is None else build(SeparationSettings, values, key)


def prepare_data(settings: Stage2Settings) -> dict[str, WindowSet]:
    """Train/val/test windows of the fold (synthetic recordings are generated on first use)."""
    data = settings.data
    if settings.data_name == "synthetic":
        root = make_synthetic_dataset(data.root, settings.synthetic)
        data = dataclasses.replace(data, root=str(root))
    return {split: load_split(data, split) for split in ("train", "val", "test")}


def tensorboard_logger(run_dir: Path):
    """A logger for :func:`predictor.training.loop.train`: each epoch to TensorBoard and the console."""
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


def _device_name(settings: Stage2Settings) -> str:
    """Where the model ran: ``cpu`` or the CUDA device's name."""
    device = getattr(settings.train, "device", "cpu") if settings.train is not None else "cpu"
    if str(device).startswith("cuda"):
        return f"{device} ({torch.cuda.get_device_name(torch.device(device))})"
    return str(device)


def trained_checkpoint(settings: Stage2Settings, scorer: Any) -> tuple[Any, dict[str, Any]]:
    """``modes.from_checkpoint``'s model, refused unless it is this run's model config and scorer."""
    path = Path(settings.modes.from_checkpoint)
    model, ckpt = load_checkpoint(path)
    plain = {k: v for k, v in ckpt["model_config"].items() if k not in HEAD_FIELDS}
    want = {k: v for k, v in settings.model.to_dict().items() if k not in HEAD_FIELDS}
    if plain != want:
        raise CheckpointError(f"modes.from_checkpoint: {path} is a model of another config "
                         f"({ {k: v for k, v in plain.items() if want.get(k) != v} }; this run's: "
                         f"{ {k: want[k] for k in plain if want.get(k) != plain[k]} })")
    if scorer is not None and ckpt.get("scorer_fingerprint") != scorer_fingerprint(scorer):
        raise CheckpointError(f"modes.from_checkpoint: {path} was trained with another scorer than this run's "
                         f"({settings.scorer_label})")
    return model, ckpt


def with_fitted_modes(model: Any, ckpt: dict[str, Any], scorer: Any, sets: dict[str, WindowSet],
                      settings: Stage2Settings, best: Path) -> tuple[Any, dict[str, Any]]:
    """The model with its multimodal head fitted, written as the run's ``best.pt`` with the head's history."""
    history = fit_modes(model, scorer, sets["train"], sets["val"], settings.modes)
    chosen = min(history, key=lambda h: h["val_score"])
    best_val = chosen["val_min_ade"]
    ckpt = ckpt | {"model_config": model.config.to_dict(), "model": model.state_dict(),
                   "modes_history": [h | {"best": best_val} for h in history]}
    best.parent.mkdir(parents=True, exist_ok=True)
    atomic_torch_save(ckpt, best)
    log.info("multimodal head (k=%d, kde_weight %g): epoch %d, best-of-%d ADE on the validation split "
             "%.3f m, KDE-NLL %.3f", settings.modes.k, settings.modes.kde_weight,
             chosen["epoch"], settings.modes.k, best_val, chosen["val_kde_nll"])
    return model, ckpt


def run_stage2(settings: Stage2Settings, run_dir: Path, config: dict[str, Any], study_cell: str | None = None
               ) -> dict[str, Any]:
    """The whole stage for one (fold, predictor, seed); writes and returns what metrics.json holds."""
    seed_everything(settings.seed)
    started = time.perf_counter()
    sets = prepare_data(settings)
    (run_dir / "data_report.json").write_text(json.dumps(json_ready(
        {split: ws.report for split, ws in sets.items()}), indent=2, default=str))
    for split, ws in sets.items():
        log.info("%s: %d windows, %d trajectories", split, len(ws), ws.n_trajectories)
    test_set = sets["test"]
    record: dict[str, Any] = {"fold": settings.data.fold, "data": settings.data_name,
                              "eth_version": settings.data.eth_version if settings.data_name == "eth_ucy" else None,
                              "model": settings.predictor,
                              "fusion": None, "seed": settings.seed, "recipe": settings.recipe,
                              "study_cell": study_cell,
                              # the all-scene model has no held-out scene: it is scored on the val parts
                              "test_split": scored_split(settings.data.fold, "test")}
    spreads = settings.sampled_cv or fit_sampled_cv(sets["train"].observed(), sets["train"].future(),
                                                     settings.n_samples, SAMPLED_CV_SEED)
    categories = settings.per_type.categorise(test_set) if settings.per_type else None
    # constant velocity, linear, sampled CV and the truth's Col-I
    reference = evaluation_record(None, test_set, sampled_cv=spreads, n_samples=settings.n_samples,
                                  best_of=settings.best_of, categories=categories, separation=settings.separation)
    base = reference["baselines"]
    base["sampled_constant_velocity"]["spreads_from"] = "config" if settings.sampled_cv else "train split"

    if settings.predictor in BASELINES:
        result = base[settings.predictor]  # one pedestrian at a time: alone = with neighbours
        record |= {"ade": result["ade"], "fde": result["fde"], "ade_best_of_20": None, "fde_best_of_20": None,
                   "ade_alone": result["ade"], "fde_alone": result["fde"], "col_pred": result["col_pred"],
                   "n_windows": len(test_set), "n_trajectories": test_set.n_trajectories,
                   "per_file": result["per_file"]}
        if categories is not None:  # alone = with neighbours, as above
            record["per_type"] = {key: dict(row["baselines"][settings.predictor]) | {
                "ade_alone": row["baselines"][settings.predictor]["ade"],
                "fde_alone": row["baselines"][settings.predictor]["fde"]} for key, row in reference["per_type"].items()}
    else:
        if settings.train.num_threads:  # train() sets it too; a head fitted on a given checkpoint needs it here
            torch.set_num_threads(int(settings.train.num_threads))
        scorer = settings.build_scorer()
        best = Path(run_dir) / settings.train.checkpoint_dir / "best.pt"
        if settings.modes.from_checkpoint is None:
            emit, writer = tensorboard_logger(run_dir)
            history = train(settings.model, settings.train, sets["train"], sets["val"], scorer, run_dir,
                            resume=settings.resume, logger=emit)
            writer.close()
            model, ckpt = load_checkpoint(best)
        else:
            model, ckpt = trained_checkpoint(settings, scorer)
            history = list(ckpt.get("history") or [])
        if settings.modes.k:
            model, ckpt = with_fitted_modes(model, ckpt, scorer, sets, settings, best)
        log.info("evaluating the best checkpoint (epoch %d) on %d test windows", ckpt["epoch"], len(test_set))
        record |= {"fusion": settings.model.fusion}
        record |= model_metrics(model, test_set, scorer, n_samples=settings.n_samples, seed=settings.seed,
                                batch_windows=settings.train.eval_batch_windows,
                                max_pairs=settings.train.eval_max_pairs, best_of=settings.best_of,
                                categories=categories, separation=settings.separation)
        if settings.modes.k:
            record |= {"modes": settings.modes.to_dict(), "modes_val_min_ade": ckpt["modes_history"][-1]["best"]}
        record |= {"best_epoch": int(ckpt["epoch"]), "epochs": len(history),
                   "scorer": settings.scorer_label,
                   "scorer_source": None if scorer is None else getattr(scorer, "source", None)}
        if settings.plots:
            plot_curves(history, run_dir / "training_curves.png")
            plot_trajectories(model, test_set, scorer, settings.trajectory_plots, run_dir / "trajectories")
    if categories is not None:  # each category's baselines beside the model's figures
        record["per_type"] = with_type_baselines(record["per_type"], reference["per_type"])
    record |= {"baselines": base, "col_gt": reference["col_gt"], "wall_seconds": time.perf_counter() - started,
               "device": _device_name(settings), "torch_threads": int(torch.get_num_threads()),
               "code_revision": code_revision(), "config": config}
    write_json(run_dir / "metrics.json", record)
    log.info("%s on fold %s: ADE %.3f m, FDE %.3f m (constant velocity %.3f / %.3f)", settings.predictor,
             settings.data.fold, record["ade"], record["fde"], base["constant_velocity"]["ade"],
             base["constant_velocity"]["fde"])
    return record
