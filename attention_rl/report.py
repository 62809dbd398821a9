"""Turn stage 1 runs (e.g. ``python -m pipelines.stage1_rl -m seed=0,1,2 env.ego_visible=true,false``) into
the test table of the crowd-navigation literature: one row per setting and policy, mean ± std over seeds.

Every ``stage1_metrics.json`` below a directory is one run (:func:`attention_rl.outputs.test_and_export`
writes it); its ``test`` block holds the trained policy and the ORCA demonstrator evaluated on the same
test episodes. ``pipelines.report`` calls this module for any such file it finds, beside the stage 2 tables.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pandas as pd

REQUIRED_KEYS = ("algo", "seed", "ego_visible", "scenario", "human_num", "test")
SETTING_KEYS = ("scenario", "human_num", "ego_visible", "schedule")
TEST_METRICS = ("success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal", "mean_discounted_reward",
                "discomfort_frequency")
# SocNavBench's figures beside CrowdNav's (attention_rl.evaluate); runs made before them show "-"
OPTIONAL_METRICS = ("mean_min_separation", "path_irregularity")
SHOWN_METRICS = TEST_METRICS + OPTIONAL_METRICS
HEADERS = {"success_rate": "success", "collision_rate": "collision", "timeout_rate": "timeout",
           "mean_time_to_goal": "time to goal (s)", "mean_discounted_reward": "discounted reward",
           "discomfort_frequency": "discomfort", "mean_min_separation": "min separation (m)",
           "path_irregularity": "path irregularity (rad)"}


class Stage1ReportError(ValueError):
    """A stage1_metrics.json that cannot be used, named by its path (a user's error: the entry points
    report its message and exit non-zero, with no traceback)."""


def find_stage1_runs(sweep_dir: Path) -> list[Path]:
    return sorted(Path(sweep_dir).rglob("stage1_metrics.json"))


def _read(path: Path) -> dict[str, Any]:
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise Stage1ReportError(f"{path}: not a readable stage1_metrics.json ({error})") from error
    if not isinstance(record, dict):
        raise Stage1ReportError(f"{path}: expected a JSON object, found {type(record).__name__}")
    missing = [key for key in REQUIRED_KEYS if key not in record]
    if missing:
        raise Stage1ReportError(f"{path}: missing keys {missing}")
    if not isinstance(record["test"], dict) or not record["test"]:
        raise Stage1ReportError(f"{path}: 'test' must map each policy to its metrics, got {record['test']!r}")
    for policy, values in record["test"].items():
        absent = [m for m in TEST_METRICS if not isinstance(values, dict) or m not in values]
        if absent:
            raise Stage1ReportError(f"{path}: test.{policy} is missing {absent}")
    return record


def schedule_label(record: dict[str, Any], path: Path) -> str:
    """The run's training schedule, from its metrics or else from Hydra's saved config beside it, so runs
    of different presets are never pooled as seeds of one setting."""
    schedule = record.get("schedule")
    if not schedule:
        config_path = path.parent / ".hydra" / "config.yaml"
        if not config_path.exists():
            return "unrecorded"
        from omegaconf import OmegaConf

        algo = OmegaConf.load(config_path).get("algo", {})
        imitation, rl, dqn = algo.get("imitation", {}), algo.get("rl"), algo.get("dqn")
        schedule = {"imitation_episodes": imitation.get("episodes"), "imitation_epochs": imitation.get("epochs")}
        if rl is not None:
            schedule["rl_episodes"] = rl.get("episodes")
            schedule["rl_batches_per_episode"] = rl.get("batches_per_episode")
            schedule["rl_target_update_episodes"] = rl.get("target_update_episodes")
        elif dqn is not None:
            schedule["dqn_timesteps"] = dqn.get("total_timesteps")
    label = f"{schedule.get('imitation_episodes')} demos x {schedule.get('imitation_epochs')} epochs"
    if "rl_episodes" in schedule:
        batches = schedule.get("rl_batches_per_episode")  # not recorded by runs before issue 24
        label = f"{label}, {schedule['rl_episodes']} RL episodes"
        if batches is not None:
            label = f"{label} x {batches} batches"
        target = schedule.get("rl_target_update_episodes")
        return label if target is None else f"{label}, target every {target}"
    return f"{label}, {schedule.get('dqn_timesteps')} DQN steps"


def scene_labels(record: dict[str, Any]) -> dict[str, str]:
    """A replay run's scenario and humans as the table shows them (the recordings' people, their mode, the ego's
    kind, the part of each recording tested on); {} for the other scenarios (their own fields)."""
    replay = record.get("replay")
    if record.get("scenario") != "replay" or not isinstance(replay, dict):
        return {}
    span = replay.get("test_span") or [0.0, 1.0]
    tested = ", ".join(replay.get("test_recordings") or [])
    return {"scenario": f"replay ({replay.get('test_mode')}, {replay.get('ego')} ego; {tested} "
                        f"{span[0]:g}-{span[1]:g})",
            "human_num": f"recorded (<= {record.get('max_humans')} nearest)"}


def collect_stage1_runs(sweep_dir: Path) -> pd.DataFrame:
    """One row per (run, tested policy)."""
    paths = find_stage1_runs(sweep_dir)
    if not paths:
        raise Stage1ReportError(f"{sweep_dir}: no stage1_metrics.json found below this directory")
    rows = []
    for path in paths:
        record = _read(path)
        for policy, values in record["test"].items():
            trained = policy != "orca_demonstrator"
            rows.append({key: record[key] for key in SETTING_KEYS if key != "schedule"}
                        | scene_labels(record) | {"schedule": schedule_label(record, path)}
                        | {"policy": policy, "seed": record["seed"], "source": str(path)}
                        | {m: values[m] for m in TEST_METRICS}
                        | {m: values.get(m, float("nan")) for m in OPTIONAL_METRICS}
                        | {"episodes": values.get("episodes"),
                           "wall_hours": record.get("wall_seconds", math.nan) / 3600 if trained else math.nan,
                           "selected_episode": record.get("selected_episode") if trained else None})
    return pd.DataFrame(rows)


def summarise_stage1(runs: pd.DataFrame) -> pd.DataFrame:
    """Mean and sample std over the runs (normally one per seed) of each (setting, policy); trained
    policies before the ORCA demonstrator."""
    keys = [*SETTING_KEYS, "policy"]
    grouped = runs.groupby(keys, sort=False, dropna=False)
    table = grouped[list(SHOWN_METRICS) + ["wall_hours"]].agg(["mean", "std"])
    table.columns = [f"{metric}_{stat}" for metric, stat in table.columns]
    table["n_runs"] = grouped["seed"].size()
    table["seeds"] = grouped["seed"].agg(lambda s: ",".join(str(v) for v in sorted(set(s))))
    table = table.reset_index()
    std_columns = [c for c in table.columns if c.endswith("_std")]
    table[std_columns] = table[std_columns].fillna(0.0)  # one seed: no spread to show
    table["is_demonstrator"] = table["policy"] == "orca_demonstrator"
    table = table.sort_values([*SETTING_KEYS, "is_demonstrator", "policy"]).drop(columns="is_demonstrator")
    return table.reset_index(drop=True)


def _cell(row: pd.Series, metric: str, digits: int) -> str:
    mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
    if mean != mean:
        return "-"
    return f"{mean:.{digits}f}±{std:.{digits}f}" if row["n_runs"] > 1 else f"{mean:.{digits}f}"


def stage1_markdown(table: pd.DataFrame) -> str:
    header = ["scenario", "humans", "ego", "schedule", "policy", "seeds", *(HEADERS[m] for m in SHOWN_METRICS),
              "wall (h)"]
    lines = ["### Stage 1: test episodes, mean ± std over seeds", "",
             "| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for _, row in table.iterrows():
        digits = {m: 2 if m == "mean_time_to_goal" else 3 for m in SHOWN_METRICS}
        cells = [str(row["scenario"]), str(row["human_num"]), "visible" if row["ego_visible"] else "invisible",
                 str(row["schedule"]),
                 str(row["policy"]), str(row["seeds"]), *(_cell(row, m, digits[m]) for m in SHOWN_METRICS),
                 _cell(row, "wall_hours", 2)]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


def plot_validation_curves(runs: pd.DataFrame, out_path: Path) -> bool:
    """Validation success and collision rate against RL episode, one line per run of ``runs`` (its
    validation.csv beside its stage1_metrics.json); False when no run has one (e.g. SB3 DQN runs)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = []
    for _, run in runs.drop_duplicates("source").iterrows():
        csv = Path(run["source"]).parent / "validation.csv"
        if not csv.exists() or csv.stat().st_size == 0:
            continue
        frame = pd.read_csv(csv)
        if frame.empty or "episode" not in frame:
            continue
        ego = "visible" if run["ego_visible"] else "invisible"
        curves.append((f"{run['scenario']} {ego} seed {run['seed']}", frame))
    if not curves:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for label, frame in curves:
        axes[0].plot(frame["episode"], frame["success_rate"], "o-", label=label)
        axes[1].plot(frame["episode"], frame["collision_rate"], "o-", label=label)
    for ax, title in zip(axes, ("validation success rate", "validation collision rate")):
        ax.set_xlabel("RL episode")
        ax.set_title(title)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return True


def make_stage1_report(sweep_dir: Path, out_dir: Path) -> tuple[str, dict[str, Path]]:
    """Write stage1_runs.csv, stage1_results.csv and the validation plot; returns the markdown section."""
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = collect_stage1_runs(sweep_dir)
    table = summarise_stage1(runs)
    written = {"stage1_runs": out_dir / "stage1_runs.csv", "stage1_results": out_dir / "stage1_results.csv"}
    runs.to_csv(written["stage1_runs"], index=False)
    table.to_csv(written["stage1_results"], index=False)
    plot_path = out_dir / "stage1_validation.png"
    if plot_validation_curves(runs, plot_path):
        written["plot_stage1_validation"] = plot_path
    return stage1_markdown(table), written
