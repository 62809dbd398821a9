"""Stage 1: train the human-human attention value network in the ORCA crowd and export its scorer.

``python -m pipelines.stage1_rl [preset=quick] [algo=sb3_dqn] [env=square_crossing] [seed=1] [resume=true]``

The run directory (Hydra's) receives: ``checkpoints/`` (imitation and RL, written atomically),
``metrics.csv`` (one row per RL episode), ``validation.csv``, SB3 logger output (``logs/``: stdout,
CSV, TensorBoard), ``eval/summary.{csv,md}`` (trained policy vs the ORCA demonstrator on the same
seeds), ``training_curves.png``, ``attention_episode.{gif,png}`` and ``scorer.pt``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import pandas as pd
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from attention_rl.evaluate import EvalConfig, evaluate, greedy_policy, orca_policy
from attention_rl.features import FeatureSpec
from attention_rl.imitation import ImitationConfig, run_imitation
from attention_rl.networks import ValueNetwork
from attention_rl.rl import RLConfig, RLTrainer, epsilon_at, make_logger
from attention_rl.scorer import atomic_torch_save, checked_torch_load, export_scorer
from crowdenv.env import CrowdEnv, EnvConfig
from pipelines.cli import hydra_task, run_command
from pipelines.config import (ConfigError, ResumeError, build, code_revision, require_int, require_positive,
                              require_range, seed_everything, set_threads)
from predictor.train import TrainingDivergedError

log = logging.getLogger("stage1")

# Validation seeds come from another base seed than the test seeds so the two sets never overlap.
VALIDATION_SEED_OFFSET = 100_000
# Version of the pipeline's checkpoints (imitation.pt, rl.pt): a resumed run refuses any other.
RESUME_FORMAT_VERSION = 1
OPTIMIZERS = ("adam", "sgd")


@dataclasses.dataclass
class Stage1Settings:
    """Everything stage 1 needs, validated before any work starts."""

    seed: int
    resume: bool
    env: EnvConfig
    spec: FeatureSpec
    network: dict[str, list[int]]
    algo: str
    imitation: ImitationConfig
    rl: RLConfig | None
    dqn: Any
    eval_every: int
    val_episodes: int
    test_episodes: int
    attention_gif: bool
    plots: bool
    num_threads: int = 1
    select_best: bool = True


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
    require_int({"episodes": imitation.episodes, "epochs": imitation.epochs,
                 "batch_size": imitation.batch_size}, "algo.imitation")
    require_positive({"lr": imitation.lr}, "algo.imitation")
    require_range({"gamma": imitation.gamma}, "algo.imitation", 0.0, 1.0, low_open=True)
    if imitation.optimizer not in OPTIMIZERS:
        raise ConfigError(f"algo.imitation.optimizer must be one of {list(OPTIMIZERS)}, got {imitation.optimizer!r}")
    rl = dqn = None
    if name == "sarl":
        rl = build(RLConfig, dict(cfg.algo.rl) | {"seed": seed}, "algo.rl")
        require_int({"episodes": rl.episodes, "batch_size": rl.batch_size, "capacity": rl.capacity,
                     "target_update_episodes": rl.target_update_episodes}, "algo.rl")
        require_int({"batches_per_episode": rl.batches_per_episode, "epsilon_decay_episodes": rl.epsilon_decay_episodes,
                     "checkpoint_every_episodes": rl.checkpoint_every_episodes,
                     "log_every_episodes": rl.log_every_episodes, "torch_threads": rl.torch_threads},
                    "algo.rl", minimum=0)
        require_positive({"lr": rl.lr}, "algo.rl")
        require_range({"epsilon_start": rl.epsilon_start, "epsilon_end": rl.epsilon_end}, "algo.rl", 0.0, 1.0)
        require_range({"gamma": rl.gamma}, "algo.rl", 0.0, 1.0, low_open=True)
        if rl.optimizer not in OPTIMIZERS:
            raise ConfigError(f"algo.rl.optimizer must be one of {list(OPTIMIZERS)}, got {rl.optimizer!r}")
    else:
        from attention_rl.sb3_dqn import DQNConfig

        dqn_values = dict(cfg.algo.dqn)
        every_steps = dqn_values.pop("checkpoint_every_steps", 10_000)
        dqn = build(DQNConfig, dqn_values | {"seed": seed}, "algo.dqn")
        require_int({"total_timesteps": dqn.total_timesteps, "batch_size": dqn.batch_size,
                     "checkpoint_every_steps": every_steps}, "algo.dqn")
        require_int({"warm_start_q_episodes": dqn.warm_start_q_episodes}, "algo.dqn", minimum=0)
        require_int({"warm_start_q_epochs": dqn.warm_start_q_epochs}, "algo.dqn")
        require_positive({"warm_start_q_lr": dqn.warm_start_q_lr, "learning_rate": dqn.learning_rate,
                          "warm_start_q_centered_weight": dqn.warm_start_q_centered_weight}, "algo.dqn")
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
    )


@dataclasses.dataclass
class RunClock:
    """Wall time of one run across resumes: the seconds earlier processes had checkpointed plus this
    process's own. Work done after a process's last checkpoint is redone on resume, so it is not counted."""

    before: float = 0.0
    started: float = dataclasses.field(default_factory=time.perf_counter)
    resumed: bool = False

    def elapsed(self) -> float:
        return self.before + time.perf_counter() - self.started

    def this_process(self) -> float:
        return time.perf_counter() - self.started

    def continue_from(self, state: dict[str, Any]) -> None:
        """Checkpoints written before this field existed carry no time: this run then counts from zero."""
        self.before = float(state.get("elapsed_seconds", 0.0))
        self.resumed = True


def schedule_of(settings: Stage1Settings) -> dict[str, int]:
    """How much training a run had: the report keeps runs of different schedules apart."""
    schedule = {"imitation_episodes": settings.imitation.episodes, "imitation_epochs": settings.imitation.epochs}
    if settings.rl is not None:
        return schedule | {"rl_episodes": settings.rl.episodes}
    return schedule | {"dqn_timesteps": settings.dqn.total_timesteps}


def make_env(settings: Stage1Settings, render: bool = False) -> CrowdEnv:
    return CrowdEnv(dataclasses.replace(settings.env), render_mode="rgb_array" if render else None)


def make_network(settings: Stage1Settings) -> ValueNetwork:
    return ValueNetwork(settings.spec, **settings.network)


# ------------------------------------------------------------------------------------------------
# checkpoints a resumed run continues from: validated before anything is restored
# ------------------------------------------------------------------------------------------------
def checkpoint_header(settings: Stage1Settings, net: ValueNetwork) -> dict[str, Any]:
    """What a resumed run must agree with: format, feature contract, network sizes, seed."""
    return {"format_version": RESUME_FORMAT_VERSION, "feature_spec": settings.spec.to_dict(),
            "net_sizes": net.sizes(), "seed": settings.seed}


def load_resume_state(path: Path, settings: Stage1Settings, net: ValueNetwork, keys: tuple[str, ...]
                      ) -> dict[str, Any]:
    """Read a checkpoint of this pipeline and refuse, naming the field, one this run cannot continue."""
    state = checked_torch_load(path, ResumeError, "stage 1 checkpoint")
    if not isinstance(state, dict):
        raise ResumeError(f"{path}: expected a dict, found {type(state).__name__}")
    header = checkpoint_header(settings, net)
    missing = [k for k in (*header, *keys) if k not in state]
    if missing:
        raise ResumeError(f"{path}: missing fields {missing} (not a checkpoint of this pipeline's format "
                          f"{RESUME_FORMAT_VERSION})")
    if state["format_version"] != RESUME_FORMAT_VERSION:
        raise ResumeError(f"{path}: format_version differs: file has {state['format_version']!r}, "
                          f"expected {RESUME_FORMAT_VERSION}")
    for field in ("feature_spec", "net_sizes"):
        got, want = state[field], header[field]
        for key in sorted(set(got) | set(want)):
            if got.get(key) != want.get(key):
                raise ResumeError(f"{path}: {field}.{key} differs: file has {got.get(key)!r}, this run has "
                                  f"{want.get(key)!r}")
    if state["seed"] != settings.seed:
        raise ResumeError(f"{path}: seed differs: file has {state['seed']!r}, this run has {settings.seed!r}")
    return state


def restore(path: Path, what: str, apply: Any) -> None:
    """Run ``apply`` (load_state_dict calls); a mismatch it meets is reported against ``path``."""
    try:
        apply()
    except (RuntimeError, KeyError, ValueError, TypeError, IndexError) as exc:
        raise ResumeError(f"{path}: cannot restore {what}: {exc}") from exc


# ------------------------------------------------------------------------------------------------
# imitation (checkpointed as one unit: demonstrations are cheap to redo, but we keep them anyway)
# ------------------------------------------------------------------------------------------------
def imitation_phase(settings: Stage1Settings, env: CrowdEnv, net: ValueNetwork, ckpt_dir: Path,
                    logger: Any, clock: RunClock) -> tuple[Any, dict[str, Any]]:
    path = ckpt_dir / "imitation.pt"
    from attention_rl.memory import ReplayMemory

    capacity = settings.rl.capacity if settings.rl else 100_000
    if settings.resume and path.exists():
        state = load_resume_state(path, settings, net, ("net", "memory", "summary"))
        memory = ReplayMemory(capacity, settings.env.max_humans)
        restore(path, "the network and replay memory",
                lambda: (net.load_state_dict(state["net"]), memory.load_state_dict(state["memory"])))
        clock.continue_from(state)
        log.info("resume: imitation restored from %s", path)
        return memory, dict(state["summary"])
    log.info("imitation: %d ORCA demonstrations, %d epochs", settings.imitation.episodes, settings.imitation.epochs)
    result = run_imitation(env, net, settings.imitation, logger=logger, capacity=capacity)
    summary = {"epoch_losses": [float(x) for x in result.epoch_losses],
               "demo_stats": {k: float(v) for k, v in result.demo_stats.items()},
               "seconds_collect": result.seconds_collect, "seconds_train": result.seconds_train}
    atomic_torch_save({**checkpoint_header(settings, net), "net": net.state_dict(),
                       "memory": result.memory.state_dict(), "summary": summary,
                       "elapsed_seconds": clock.elapsed()}, path)
    log.info("imitation done: final loss %.5f, demos %s", result.epoch_losses[-1], summary["demo_stats"])
    return result.memory, summary


# ------------------------------------------------------------------------------------------------
# RL (SARL): episodes in chunks between validations; checkpoint every few episodes
# ------------------------------------------------------------------------------------------------
def validation_seeds_config(settings: Stage1Settings) -> EvalConfig:
    return EvalConfig(episodes=settings.val_episodes, seed=settings.seed + VALIDATION_SEED_OFFSET,
                      gamma=settings.rl.gamma if settings.rl else settings.imitation.gamma)


def rl_phase(settings: Stage1Settings, env: CrowdEnv, eval_env: CrowdEnv, net: ValueNetwork, memory: Any,
             run_dir: Path, ckpt_dir: Path, logger: Any, clock: RunClock) -> tuple[RLTrainer, list[dict[str, Any]]]:
    cfg = settings.rl
    trainer = RLTrainer(env, net, cfg, memory=memory, logger=logger)
    rl_ckpt = ckpt_dir / "rl.pt"
    validation_path = run_dir / "validation.csv"
    validations: list[dict[str, Any]] = []
    if settings.resume and rl_ckpt.exists():
        # RLTrainer.resume(path) is torch.load + load_state_dict; validated here first
        state = load_resume_state(rl_ckpt, settings, net, ("net", "target_net", "optimizer", "episode", "rng",
                                                           "memory", "history"))
        restore(rl_ckpt, "the RL trainer", lambda: trainer.load_state_dict(state))
        validations = list(state.get("validations", []))
        clock.continue_from(state)
        log.info("resume: RL continues at episode %d of %d", trainer.episode, cfg.episodes)
    else:
        trainer.update_target()  # the target starts from the imitation network

    def save() -> None:
        state = trainer.state_dict() | checkpoint_header(settings, net)
        state["validations"] = validations
        state["elapsed_seconds"] = clock.elapsed()
        atomic_torch_save(state, rl_ckpt)
        write_history(trainer.history, run_dir / "metrics.csv")
        pd.DataFrame(validations).to_csv(validation_path, index=False)

    every_ckpt = max(1, cfg.checkpoint_every_episodes or settings.eval_every)
    progress = tqdm(total=cfg.episodes, initial=trainer.episode, desc="RL episodes", unit="ep",
                    mininterval=2.0, dynamic_ncols=True)
    while trainer.episode < cfg.episodes:
        row = trainer.train_episode()
        if not math.isfinite(row["loss"]) and len(trainer.memory) and cfg.batches_per_episode:
            # stop before the diverged network reaches a checkpoint: rl.pt stays the last good one
            raise TrainingDivergedError(f"non-finite TD loss {row['loss']} at RL episode {trainer.episode}; "
                                        f"last good checkpoint kept at "
                                        f"{rl_ckpt if rl_ckpt.exists() else '(none yet)'}")
        progress.update(1)
        progress.set_postfix(event=row["event"], eps=f"{row['epsilon']:.2f}", loss=f"{row['loss']:.4f}",
                             refresh=False)
        if trainer.episode % settings.eval_every == 0 or trainer.episode == cfg.episodes:
            summary = evaluate(eval_env, {"sarl_greedy": greedy_policy(net, cfg.gamma)},
                               _seeds(validation_seeds_config(settings)), cfg.gamma)
            record = {"episode": trainer.episode, "epsilon": epsilon_at(cfg, trainer.episode - 1),
                      **summary.loc["sarl_greedy"].to_dict()}
            validations.append({k: float(v) for k, v in record.items()})
            if is_better(record, validations[:-1]):
                # model selection on the validation seeds (never the test seeds): value-based RL is
                # known to oscillate, so the best validated network is the one tested and exported
                atomic_torch_save({"episode": trainer.episode, "net": net.state_dict(), "validation": record},
                                  ckpt_dir / "best_net.pt")
            log.info("validation at episode %d: success %.3f collision %.3f time %.2f s",
                     trainer.episode, record["success_rate"], record["collision_rate"], record["mean_time_to_goal"])
            for key in ("success_rate", "collision_rate", "mean_time_to_goal", "mean_discounted_reward"):
                logger.record(f"validation/{key}", record[key])
            logger.dump(trainer.episode)
            save()
        elif trainer.episode % every_ckpt == 0:
            save()
    progress.close()
    save()
    return trainer, validations


def validation_score(record: dict[str, Any]) -> tuple[float, float, float]:
    """Higher is better: success first, then fewer collisions, then a shorter time to goal."""
    time_to_goal = record.get("mean_time_to_goal")
    time_to_goal = float("inf") if time_to_goal is None or time_to_goal != time_to_goal else float(time_to_goal)
    return float(record["success_rate"]), -float(record["collision_rate"]), -time_to_goal


def is_better(record: dict[str, Any], earlier: list[dict[str, Any]]) -> bool:
    return all(validation_score(record) > validation_score(other) for other in earlier)


def select_best_network(net: ValueNetwork, ckpt_dir: Path) -> int | None:
    """Load the best validated network into ``net``; returns its RL episode (None if there is none)."""
    path = ckpt_dir / "best_net.pt"
    if not path.exists():
        return None
    state = checked_torch_load(path, ResumeError, "best-network checkpoint")
    net.load_state_dict(state["net"])
    return int(state["episode"])


def attention_spread(net: ValueNetwork, memory: Any, samples: int = 2000) -> dict[str, float]:
    """How far the scorer is from uniform weights on stored states: the std of its logits across each
    state's neighbours and the mean largest weight. A std of ~0 means a collapsed attention MLP (e.g.
    dead ReLUs after a too large imitation learning rate): stage 2 would then get uniform weights."""
    n = len(memory)
    if n == 0:
        return {"logit_std": float("nan"), "mean_max_weight": float("nan")}
    idx = torch.from_numpy(np.linspace(0, n - 1, min(n, samples)).astype(np.int64))
    with torch.no_grad():
        features = memory.features_batch(idx)
        weights, logits, _ = net.scorer(features)
    mask = features.pair_mask
    counts = mask.sum(-1)
    keep = counts > 1
    mean = (logits * mask).sum(-1, keepdim=True) / counts.clamp_min(1)[..., None]
    var = (((logits - mean) * mask) ** 2).sum(-1) / counts.clamp_min(1)
    return {"logit_std": float(var[keep].sqrt().mean()) if keep.any() else float("nan"),
            "mean_max_weight": float(weights.max(-1).values[keep].mean()) if keep.any() else float("nan")}


def _seeds(config: EvalConfig) -> list[int]:
    from attention_rl.evaluate import eval_seeds

    return eval_seeds(config)


def write_history(history: list[dict[str, Any]], path: Path) -> None:
    """Rewritten whole from the checkpointed history, so a resumed run neither loses nor repeats rows."""
    tmp = path.with_suffix(".csv.tmp")
    pd.DataFrame(history).to_csv(tmp, index=False)
    tmp.replace(path)


# ------------------------------------------------------------------------------------------------
# SB3 DQN (second algorithm)
# ------------------------------------------------------------------------------------------------
def warm_start_q(settings: Stage1Settings, env: CrowdEnv, net: ValueNetwork, model: Any, run_dir: Path) -> None:
    """Regress DQN's Q network on the imitation network's look-ahead values (attention_rl.sb3_dqn)."""
    from attention_rl.sb3_dqn import action_agreement, collect_lookahead_targets, distill_lookahead_q

    dqn = settings.dqn
    log.info("DQN warm start: look-ahead targets of %d greedy episodes, %d epochs", dqn.warm_start_q_episodes,
             dqn.warm_start_q_epochs)
    started = time.perf_counter()
    observations, targets, stats = collect_lookahead_targets(env, net, dqn.gamma, dqn.warm_start_q_episodes,
                                                             settings.seed)
    losses = distill_lookahead_q(model, observations, targets, dqn.warm_start_q_epochs, dqn.warm_start_q_lr,
                                 dqn.batch_size, settings.seed, dqn.warm_start_q_centered_weight)
    record = {"greedy_episodes": stats, "epoch_losses": losses, "seconds": time.perf_counter() - started,
              # on the states it was fit to
              "action_agreement": action_agreement(model, observations, targets)}
    (run_dir / "dqn_warm_start.json").write_text(json.dumps(record, indent=2))
    log.info("DQN warm start done: %d states, loss %.5f -> %.5f, action agreement %.3f, greedy success %.3f",
             int(stats["states"]), losses[0], losses[-1], record["action_agreement"], stats.get("success_rate", 0.0))


def dqn_phase(settings: Stage1Settings, env: CrowdEnv, net: ValueNetwork, cfg: DictConfig, run_dir: Path,
              ckpt_dir: Path, logger: Any, clock: RunClock) -> Any:
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import CheckpointCallback

    from attention_rl.sb3_dqn import make_dqn

    zip_path = ckpt_dir / "dqn_last.zip"
    clock_path = ckpt_dir / "dqn_elapsed.json"  # SB3's zip has no room for our wall clock
    if settings.resume and zip_path.exists():
        if clock_path.exists():
            clock.continue_from(json.loads(clock_path.read_text()))
        model = DQN.load(zip_path, env=env, device="cpu")
        buffer_path = ckpt_dir / "dqn_replay_buffer.pkl"
        if buffer_path.exists():
            model.load_replay_buffer(buffer_path)
        log.info("resume: DQN continues at step %d of %d", model.num_timesteps, settings.dqn.total_timesteps)
    else:
        model = make_dqn(env, settings.dqn, warm_start=net, spec=settings.spec)
        if settings.dqn.warm_start_q_episodes > 0:
            warm_start_q(settings, env, net, model, run_dir)
    model.set_logger(logger)
    every = int(cfg.algo.dqn.get("checkpoint_every_steps", 10_000))

    class AtomicCheckpoint(CheckpointCallback):
        """SB3's checkpoint callback, but each save goes to a temporary file first, then renamed."""

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq == 0:
                tmp = ckpt_dir / "dqn_last.tmp.zip"
                self.model.save(tmp)
                tmp.replace(zip_path)
                self.model.save_replay_buffer(ckpt_dir / "dqn_replay_buffer.tmp.pkl")
                (ckpt_dir / "dqn_replay_buffer.tmp.pkl").replace(ckpt_dir / "dqn_replay_buffer.pkl")
                clock_tmp = clock_path.with_suffix(".tmp")
                clock_tmp.write_text(json.dumps({"elapsed_seconds": clock.elapsed()}))
                clock_tmp.replace(clock_path)
            return True

    remaining = settings.dqn.total_timesteps - model.num_timesteps
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=AtomicCheckpoint(every, str(ckpt_dir)),
                    reset_num_timesteps=False, progress_bar=False)
    tmp = ckpt_dir / "dqn_last.tmp.zip"
    model.save(tmp)
    tmp.replace(zip_path)
    return model


# ------------------------------------------------------------------------------------------------
# outputs: test evaluation, scorer, plots
# ------------------------------------------------------------------------------------------------
def plot_training_curves(history: pd.DataFrame, validations: pd.DataFrame, path: Path) -> None:
    """Return, success rate, epsilon and loss per episode (rolling means) and validation success."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if history.empty:
        return
    window = max(1, len(history) // 50)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ep = history["episode"]
    axes[0, 0].plot(ep, history["discounted_return"].rolling(window, min_periods=1).mean())
    axes[0, 0].set_title("discounted return (rolling mean)")
    success = (history["event"] == "success").astype(float).rolling(window, min_periods=1).mean()
    axes[0, 1].plot(ep, success, label="training episodes")
    if not validations.empty:
        axes[0, 1].plot(validations["episode"], validations["success_rate"], "o-", label="validation")
    axes[0, 1].set_title("success rate")
    axes[0, 1].legend()
    axes[1, 0].plot(ep, history["epsilon"])
    axes[1, 0].set_title("epsilon")
    axes[1, 1].plot(ep, history["loss"].rolling(window, min_periods=1).mean())
    axes[1, 1].set_yscale("log")
    axes[1, 1].set_title("TD loss (rolling mean)")
    for ax in axes.flat:
        ax.set_xlabel("episode")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def attention_episode(settings: Stage1Settings, net: ValueNetwork, gamma: float, run_dir: Path) -> None:
    """One test episode drawn with each human's attention weight (GIF + the busiest frame as PNG)."""
    from attention_rl.obs import observation_features
    from attention_rl.rl import greedy_action
    from crowdenv.render import save_episode

    env = make_env(settings, render=True)
    obs, _ = env.reset(seed=settings.seed)
    frames, done = [], False
    while not done:
        with torch.no_grad():
            _, weights = net(observation_features(obs, settings.spec))
        env.set_attention(weights.reshape(-1)[1:1 + env.num_humans].numpy())
        frames.append(env.render())
        obs, _, terminated, truncated, _ = env.step(greedy_action(env, net, obs, gamma))
        done = terminated or truncated
    frames.append(env.render())
    save_episode(frames, run_dir / "attention_episode.gif")
    import imageio.v2 as imageio

    imageio.imwrite(run_dir / "attention_episode.png", frames[len(frames) // 2])
    env.close()


@hydra.main(config_path="../conf", config_name="stage1", version_base="1.3")
@hydra_task
def main(cfg: DictConfig) -> dict[str, Any]:
    settings = settings_from_config(cfg)
    run_dir = Path(HydraConfig.get().runtime.output_dir)
    ckpt_dir = run_dir / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    seed_everything(settings.seed)
    set_threads(settings.num_threads)
    clock = RunClock()

    env = make_env(settings)
    env.action_space.seed(settings.seed)
    eval_env = make_env(settings)
    net = make_network(settings)
    logger = make_logger(run_dir / "logs")
    memory, imitation_summary = imitation_phase(settings, env, net, ckpt_dir, logger, clock)

    gamma = settings.rl.gamma if settings.rl else settings.dqn.gamma
    selected_episode = None
    spread: dict[str, float] = {}
    if settings.algo == "sarl":
        trainer, validation_rows = rl_phase(settings, env, eval_env, net, memory, run_dir, ckpt_dir, logger, clock)
        selected_episode = select_best_network(net, ckpt_dir) if settings.select_best else None
        if selected_episode is not None:
            log.info("testing and exporting the best validated network (RL episode %d)", selected_episode)
        spread = attention_spread(net, trainer.memory)
        log.info("attention: logit std across neighbours %.4f, mean largest weight %.3f", spread["logit_std"],
                 spread["mean_max_weight"])
        if spread["logit_std"] < 1e-3:
            log.warning("the attention scorer is (nearly) uniform: its logits do not depend on the neighbour; "
                        "stage 2 will get uniform weights (try a smaller algo.imitation.lr)")
        policy = greedy_policy(net, gamma)
        scorer_source: Any = net
        history, validations = pd.DataFrame(trainer.history), pd.DataFrame(validation_rows)
    else:
        from attention_rl.sb3_dqn import dqn_policy, dqn_scorer

        model = dqn_phase(settings, env, net, cfg, run_dir, ckpt_dir, logger, clock)
        policy = dqn_policy(model)
        scorer_source = dqn_scorer(model)
        history, validations = pd.DataFrame(), pd.DataFrame()

    log.info("test: %d episodes for the trained policy and the ORCA demonstrator", settings.test_episodes)
    test_cfg = EvalConfig(episodes=settings.test_episodes, seed=settings.seed, gamma=gamma)
    summary = evaluate(eval_env, {settings.algo: policy, "orca_demonstrator": orca_policy()}, _seeds(test_cfg),
                       gamma, out_dir=run_dir / "eval")
    log.info("test results:\n%s", (run_dir / "eval" / "summary.md").read_text())

    metrics = {"algo": settings.algo, "seed": settings.seed, "ego_visible": settings.env.ego_visible,
               "scenario": settings.env.scenario, "human_num": settings.env.human_num,
               "test": {name: {k: (float(v) if isinstance(v, (int, float, np.number)) else v)
                               for k, v in row.items()} for name, row in summary.to_dict("index").items()},
               "imitation": imitation_summary,
               # across resumes; the second figure is this process alone
               "wall_seconds": clock.elapsed(), "wall_seconds_this_process": clock.this_process(),
               "resumed": clock.resumed,
               "selected_episode": selected_episode, "attention": spread, "schedule": schedule_of(settings)}
    provenance = {"config": OmegaConf.to_container(cfg, resolve=True), "code_revision": code_revision(),
                  "training_metrics": metrics}
    export_scorer(scorer_source, run_dir / "scorer.pt", provenance)
    (run_dir / "stage1_metrics.json").write_text(json.dumps(metrics, indent=2, default=str))
    if settings.plots and settings.algo == "sarl":
        plot_training_curves(history, validations, run_dir / "training_curves.png")
    if settings.attention_gif and settings.algo == "sarl":
        attention_episode(settings, net, gamma, run_dir)
    log.info("stage 1 done in %.1f s; scorer at %s", metrics["wall_seconds"], run_dir / "scorer.pt")
    return metrics


if __name__ == "__main__":
    run_command(main)
