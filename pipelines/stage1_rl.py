"""Stage 1: train the human-human attention value network in the ORCA crowd and export its scorer.

``python -m pipelines.stage1_rl [preset=quick] [algo=sb3_dqn] [env=square_crossing] [seed=1] [resume=true]``

The run directory (Hydra's) receives: ``checkpoints/`` (imitation and RL, written atomically),
``metrics.csv`` (one row per RL episode), ``validation.csv``, SB3 logger output (``logs/``: stdout,
CSV, TensorBoard), ``eval/summary.{csv,md}`` (trained policy vs the ORCA demonstrator on the same
seeds), ``training_curves.png``, ``attention_episode.{gif,png}`` and ``scorer.pt``.

This module is config -> call -> outputs: :func:`settings_from_config` validates the composed config,
:func:`attention_rl.training.train_stage1` trains (imitation, RL or DQN, checkpoints, resume), and
:func:`test_and_export` plus :mod:`attention_rl.plots` write the results.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from attention_rl.evaluate import EvalConfig, eval_seeds, evaluate, orca_policy
from attention_rl.features import FeatureSpec
from attention_rl.imitation import ImitationConfig
from attention_rl.plots import attention_episode, plot_training_curves
from attention_rl.rl import RLConfig
from attention_rl.scorer import export_scorer
from attention_rl.training import (  # noqa: F401 (the loop's names, re-exported for older callers)
    RESUME_FORMAT_VERSION,
    VALIDATION_SEED_OFFSET,
    RunClock,
    Stage1Result,
    Stage1Settings,
    attention_spread,
    checkpoint_header,
    imitation_phase,
    is_better,
    load_resume_state,
    make_env,
    make_network,
    restore,
    rl_phase,
    schedule_of,
    select_best_network,
    train_stage1,
    validation_score,
    write_history,
)
from crowdenv.env import EnvConfig
from pipelines.cli import hydra_task, run_command
from pipelines.config import ConfigError, build, code_revision, require_int
from pipelines.schema import register

log = logging.getLogger("stage1")

register("stage1")  # the config groups' schemas, before Hydra composes


def settings_from_config(cfg: DictConfig) -> Stage1Settings:
    """Turn the composed Hydra config into typed settings; every error names its key."""
    seed = cfg.seed
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be a non-negative int, got {seed!r}")
    env = build(EnvConfig, cfg.env, "env")
    spec = build(FeatureSpec, cfg.features, "features")
    network = OmegaConf.to_container(cfg.network, resolve=True)
    for key in ("mlp1_dims", "mlp2_dims", "attention_dims", "mlp3_dims"):
        dims = network.get(key)
        if not isinstance(dims, list) or not dims or any(not isinstance(d, int) or d < 1 for d in dims):
            raise ConfigError(f"network.{key} must be a list of positive ints, got {dims!r}")
    name = cfg.algo.get("name")
    if name not in ("sarl", "sb3_dqn"):
        raise ConfigError(f"algo.name must be 'sarl' or 'sb3_dqn', got {name!r}")
    imitation = build(ImitationConfig, dict(cfg.algo.imitation) | {"seed": seed}, "algo.imitation")
    rl = dqn = every_steps = None
    if name == "sarl":
        rl = build(RLConfig, dict(cfg.algo.rl) | {"seed": seed}, "algo.rl")
    else:
        from attention_rl.sb3_dqn import DQNConfig

        dqn_values = dict(cfg.algo.dqn)
        every_steps = dqn_values.pop("checkpoint_every_steps", 10_000)
        require_int({"checkpoint_every_steps": every_steps}, "algo.dqn")
        dqn = build(DQNConfig, dqn_values | {"seed": seed}, "algo.dqn")
    require_int({"every_episodes": cfg.eval.every_episodes, "val_episodes": cfg.eval.val_episodes,
                 "test_episodes": cfg.eval.test_episodes}, "eval")
    threads = cfg.get("num_threads", 1)
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"num_threads must be an int >= 1, got {threads!r}")
    return Stage1Settings(
        seed=seed, resume=bool(cfg.resume), env=env, spec=spec, network=network, algo=name,
        imitation=imitation, rl=rl, dqn=dqn, eval_every=int(cfg.eval.every_episodes),
        val_episodes=int(cfg.eval.val_episodes), test_episodes=int(cfg.eval.test_episodes),
        attention_gif=bool(cfg.eval.attention_gif), plots=bool(cfg.plots), num_threads=threads,
        select_best=bool(cfg.eval.get("select_best", True)),
        dqn_checkpoint_every_steps=int(every_steps) if dqn is not None else 10_000,
    )


def test_and_export(settings: Stage1Settings, result: Stage1Result, cfg: DictConfig, run_dir: Path
                    ) -> dict[str, Any]:
    """The outputs: the test episodes (trained policy vs the ORCA demonstrator on the same seeds), the
    metrics file and the exported scorer."""
    gamma = settings.gamma
    log.info("test: %d episodes for the trained policy and the ORCA demonstrator", settings.test_episodes)
    test_cfg = EvalConfig(episodes=settings.test_episodes, seed=settings.seed, gamma=gamma)
    summary = evaluate(result.eval_env, {settings.algo: result.policy, "orca_demonstrator": orca_policy()},
                       eval_seeds(test_cfg), gamma, out_dir=run_dir / "eval")
    log.info("test results:\n%s", (run_dir / "eval" / "summary.md").read_text())
    clock = result.clock
    metrics = {"algo": settings.algo, "seed": settings.seed, "ego_visible": settings.env.ego_visible,
               "scenario": settings.env.scenario, "human_num": settings.env.human_num,
               "test": {name: {k: (float(v) if isinstance(v, (int, float, np.number)) else v)
                               for k, v in row.items()} for name, row in summary.to_dict("index").items()},
               "imitation": result.imitation_summary,
               # across resumes; the second figure is this process alone
               "wall_seconds": clock.elapsed(), "wall_seconds_this_process": clock.this_process(),
               "resumed": clock.resumed,
               "selected_episode": result.selected_episode, "attention": result.attention,
               "schedule": schedule_of(settings)}
    provenance = {"config": OmegaConf.to_container(cfg, resolve=True), "code_revision": code_revision(),
                  "training_metrics": metrics}
    export_scorer(result.scorer_source, run_dir / "scorer.pt", provenance)
    (run_dir / "stage1_metrics.json").write_text(json.dumps(metrics, indent=2, default=str))
    return metrics


@hydra.main(config_path="../conf", config_name="stage1", version_base="1.3")
@hydra_task
def main(cfg: DictConfig) -> dict[str, Any]:
    settings = settings_from_config(cfg)
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    result = train_stage1(settings, run_dir)
    metrics = test_and_export(settings, result, cfg, run_dir)
    if settings.plots and settings.algo == "sarl":
        plot_training_curves(result.history, result.validations, run_dir / "training_curves.png")
    if settings.attention_gif and settings.algo == "sarl":
        attention_episode(settings, result.net, settings.gamma, run_dir)
    log.info("stage 1 done in %.1f s; scorer at %s", metrics["wall_seconds"], run_dir / "scorer.pt")
    return metrics


if __name__ == "__main__":
    run_command(main)
