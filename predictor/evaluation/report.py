"""Stage 2 results tables (markdown + CSV) and comparison plots from a sweep's ``metrics.json`` files.

Every ``metrics.json`` below a directory is one stage 2 run (one fold, model, fusion and seed).  Baselines
come from dedicated ``predictor=constant_velocity`` / ``predictor=linear`` runs when the sweep has them,
otherwise from the ``baselines`` block that every Social-LSTM run writes for the very same windows.
``python -m pipelines.report`` puts these sections beside stage 1's (:mod:`attention_rl.report`) and the
attention study's (:mod:`predictor.evaluation.study`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from predictor.evaluation.simulated import simulated_dataset
from predictor.evaluation.study import scorer_label, variant_tags

FOLD_ORDER = ["eth", "hotel", "univ", "zara1", "zara2"]
FOLD_LABELS = {"eth": "ETH", "hotel": "HOTEL", "univ": "UNIV", "zara1": "ZARA1", "zara2": "ZARA2"}
# The paper's six-row table: UNIV split into its two recordings (per-file entries of the univ fold).
PAPER_ROWS = [
    ("ETH", "eth", None),
    ("HOTEL", "hotel", None),
    ("ZARA1", "zara1", None),
    ("ZARA2", "zara2", None),
    ("UNIV1", "univ", "students001"),
    ("UNIV3", "univ", "students003"),
]
MODEL_ORDER = [
    "Constant velocity",
    "Sampled constant velocity",
    "Linear",
    "Social-LSTM",
    "Attention-Social-LSTM (embed)",
    "Attention-Social-LSTM (weighted)",
    "Attention-Social-LSTM (embed) [random scorer]",
    "Social-LSTM [improved]",
    "Attention-Social-LSTM (embed) [improved]",
    "Attention-Social-LSTM (weighted) [improved]",
    "Attention-Social-LSTM (embed) [improved, random scorer]",
    "Attention-Social-LSTM (embed) [improved, distance scorer]",
    "Attention-Social-LSTM (embed) [improved, nearest-5]",
]
GROUND_TRUTH = "Ground truth"  # only its Col-I: how often the recorded people come within 0.2 m
REQUIRED_KEYS = ("fold", "model", "seed", "ade", "fde", "per_file")


def fold_key(record: dict[str, Any]) -> str:
    """A run's test set: its fold on recorded people, ``<fold>@<solver>`` on simulated crowds (ORCA's ETH file is
    not ETH, nor the social-force one's), so the tables never pool the two."""
    dataset = simulated_dataset(record)
    return record["fold"] if dataset is None else f"{record['fold']}@{dataset}"


def fold_label(key: str) -> str:
    """``ETH`` for a real fold, ``ETH (orca)`` for a simulated one."""
    fold, _, dataset = key.partition("@")
    label = FOLD_LABELS.get(fold, fold.upper())
    return f"{label} ({dataset})" if dataset else label


def ordered_fold_keys(keys: Any) -> list[str]:
    """The fold keys of ``keys`` that name one of the five folds, in the folds' order (then by dataset)."""
    present = {k for k in keys if isinstance(k, str) and k.partition("@")[0] in FOLD_ORDER}
    return sorted(present, key=lambda k: (FOLD_ORDER.index(k.partition("@")[0]), k.partition("@")[2]))


def _one_dataset(keys: list[str]) -> bool:
    """Whether the fold keys are all of one kind (recorded people, or one simulator): only then is AVG a mean."""
    return len({k.partition("@")[2] for k in keys}) <= 1


class ReportError(ValueError):
    """A metrics.json that cannot be used, named by its path (a user error: pipelines.cli answers it in one line)."""


def model_label(model: str, fusion: str | None, recipe: str | None = None, scorer: str | None = None,
                modes: dict[str, Any] | None = None, variant: list[str] | None = None) -> str:
    """One display name per (model, fusion, recipe, scorer, variant) so seeds of the same variant pool together;
    runs without a recorded recipe are the paper's (they predate the recipes); ``scorer`` is
    ``predictor.evaluation.study.scorer_label`` (``default`` is not shown), ``variant`` its ``variant_tags``."""
    if model == "constant_velocity":
        return "Constant velocity"
    if model == "sampled_constant_velocity":
        return "Sampled constant velocity"
    if model == "linear":
        return "Linear"
    name = "Social-LSTM" if fusion in (None, "none") else f"Attention-Social-LSTM ({fusion})"
    tags = [] if recipe in (None, "paper") else [recipe]
    if scorer not in (None, "default") and fusion not in (None, "none"):
        base, _, limit = scorer.partition("+nearest")
        if base != "default":
            tags.append(f"{base} scorer")
        if limit:
            tags.append(f"nearest-{limit}")
    if modes and modes.get("k"):
        extras = (["scaled"] if modes.get("scale") else []) + (
            [f"kde {modes['kde_weight']:g}"] if modes.get("kde_weight") else [])
        tags.append(f"{modes['k']} hypotheses, {'+'.join([modes.get('loss', 'wta'), *extras])}")
    tags += list(variant or [])
    return f"{name} [{', '.join(tags)}]" if tags else name


def _read_metrics(path: Path) -> dict[str, Any]:
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise ReportError(f"{path}: not a readable metrics.json ({error})") from error
    missing = [key for key in REQUIRED_KEYS if key not in record]
    if missing:
        raise ReportError(f"{path}: missing keys {missing}")
    return record


Sources = Path | Sequence[Path]  # one sweep directory, or several read as one (pipelines.report --with)


def read_records(sweep_dir: Sources) -> list[tuple[Path, dict[str, Any]]]:
    """Every metrics.json below ``sweep_dir`` (one directory or several) with its path, checked (a bad one is
    named)."""
    dirs = [Path(sweep_dir)] if isinstance(sweep_dir, (str, Path)) else [Path(d) for d in sweep_dir]
    paths = sorted(path for d in dirs for path in d.rglob("metrics.json"))
    if not paths:
        raise ReportError(f"{', '.join(map(str, dirs))}: no metrics.json found below this directory")
    return [(path, _read_metrics(path)) for path in paths]


def collect_runs(sweep_dir: Sources) -> pd.DataFrame:
    """One row per (run, scene row): fold-level rows have ``file`` = None, per-file rows name the file."""
    rows: list[dict[str, Any]] = []
    dedicated_baselines: set[tuple[str, str]] = set()
    records = read_records(sweep_dir)
    for _, record in records:
        if record["model"] in ("constant_velocity", "linear"):
            dedicated_baselines.add((fold_key(record), record["model"]))

    def add(record: dict[str, Any], label: str, source: Path) -> None:
        base = {"fold": fold_key(record), "model": label, "seed": record["seed"], "source": str(source)}
        rows.append(
            base
            | {
                "file": None,
                "ade": record.get("ade"),  # None for sampled constant velocity: it has samples only
                "fde": record.get("fde"),
                "ade_best_of_20": record.get("ade_best_of_20"),
                "fde_best_of_20": record.get("fde_best_of_20"),
                "ade_alone": record.get("ade_alone"),
                "fde_alone": record.get("fde_alone"),
                "col_pred": record.get("col_pred"),
                "kde_nll": record.get("kde_nll"),
                "ade_sample_mean": record.get("ade_sample_mean"),
                "best_of": record.get("best_of"),
                "n_trajectories": record.get("n_trajectories"),
                **{f"{key}_separated": (record.get("separated") or {}).get(key) for key in SEPARATED_FIGURES},
            }
        )
        for stem, entry in record.get("per_file", {}).items():
            rows.append(
                base
                | {
                    "file": stem,
                    "ade": entry["ade"],
                    "fde": entry["fde"],
                    "ade_best_of_20": entry.get("ade_best_of_20"),
                    "fde_best_of_20": entry.get("fde_best_of_20"),
                    "n_trajectories": entry.get("n_trajectories"),
                }
            )

    seen_embedded: set[tuple[str, str]] = set()
    # newer records (with Col-I, col_gt) first: their baseline blocks are the complete ones
    records.sort(key=lambda item: item[1].get("col_gt") is None)
    for path, record in records:
        add(record, model_label(record["model"], record.get("fusion"), record.get("recipe"), scorer_label(record),
                                record.get("modes"), variant_tags(record)), path)
        for name, baseline in (record.get("baselines") or {}).items():
            key = (fold_key(record), name)
            # Deterministic baselines are identical across seeds and variants: count them once per fold.
            if key in dedicated_baselines or key in seen_embedded:
                continue
            seen_embedded.add(key)
            # a baseline predicts each pedestrian on its own: alone = with the others
            add({"ade_alone": baseline.get("ade"), "fde_alone": baseline.get("fde")} | baseline
                | {"fold": fold_key(record), "model": name, "seed": 0}, model_label(name, None), path)
        if record.get("col_gt") is not None and (fold_key(record), GROUND_TRUTH) not in seen_embedded:
            seen_embedded.add((fold_key(record), GROUND_TRUTH))
            rows.append({"fold": fold_key(record), "model": GROUND_TRUTH, "seed": 0, "source": str(path),
                         "file": None, "col_pred": record["col_gt"]})
    return pd.DataFrame(rows)


NEIGHBOUR_KEYS = ("ade", "ade_alone", "fde", "fde_alone", "col_pred")
SEPARATED_FIGURES = ("ade", "fde", "col_pred", "col_gt", "moved_m")  # metrics.json's `separated` (eval.separation)
SEPARATED_KEYS = ("ade", "col_pred", *(f"{key}_separated" for key in SEPARATED_FIGURES))
SAMPLE_KEYS = ("kde_nll", "ade_sample_mean")


def fold_means(runs: pd.DataFrame, keys: tuple[str, ...]) -> pd.DataFrame:
    """Per fold and model, the mean over seeds of ``keys``, plus their five-fold averages (AVG: only for a model
    with every fold)."""
    folds = runs[runs["file"].isna()] if "file" in runs else runs
    records = []
    keys_present = ordered_fold_keys(set(folds["fold"]))
    for fold in keys_present:
        for model, part in folds[folds["fold"] == fold].groupby("model", sort=False):
            records.append({"scene": fold_label(fold), "model": model,
                            **{key: pd.to_numeric(part.get(key), errors="coerce").mean() for key in keys},
                            "n_seeds": len(part)})
    table = pd.DataFrame(records)
    if table.empty or not _one_dataset(keys_present):
        return table
    n = table["scene"].nunique()
    averages = [{"scene": "AVG", "model": model, **part[list(keys)].mean(skipna=False).to_dict(),
                 "n_seeds": int(part["n_seeds"].min())}
                for model, part in table.groupby("model", sort=False) if len(part) == n]
    return pd.concat([table, pd.DataFrame(averages)], ignore_index=True)


def neighbour_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per fold and model (mean over seeds): ADE, ADE with every pedestrian predicted alone, and Col-I
    (the share of predicted trajectories that collide, TrajNet++'s 0.2 m), plus their five-fold averages."""
    table = fold_means(runs, NEIGHBOUR_KEYS)
    return table[table["model"] != "Sampled constant velocity"] if not table.empty else table  # samples only


def sample_markdown(table: pd.DataFrame) -> str:
    """'KDE-NLL / mean ADE over the samples' cells: how likely the truth is under the samples, and whether a
    sampler runs away."""
    if table.empty or table["kde_nll"].isna().all():
        return ""
    order = [m for m in MODEL_ORDER if m in set(table["model"])] + sorted(set(table["model"]) - set(MODEL_ORDER))
    order = [m for m in order if table[table["model"] == m]["kde_nll"].notna().any()]

    def cell(r: pd.Series, model: str) -> str:
        return "-" if r["kde_nll"] != r["kde_nll"] else f"{r['kde_nll']:.2f} / {r['ade_sample_mean']:.2f}"

    return _grid_markdown(table, "Samples: KDE-NLL (nats, lower is better) / mean ADE over the samples (m)",
                          order, cell)


def neighbour_markdown(table: pd.DataFrame) -> str:
    """'ADE / ADE alone / Col-I' cells: what the neighbours are worth, and how often predictions collide."""
    if table.empty:
        return ""
    order = [m for m in [*MODEL_ORDER, GROUND_TRUTH] if m in set(table["model"])]
    order += sorted(set(table["model"]) - set(order))

    def num(value: float, fmt: str, scale: float = 1.0) -> str:
        return "-" if value is None or value != value else format(scale * value, fmt)

    def cell(r: pd.Series, model: str) -> str:
        col = num(r["col_pred"], ".1f", 100.0)
        return col if model == GROUND_TRUTH else f"{num(r['ade'], '.3f')} / {num(r['ade_alone'], '.3f')} / {col}"

    return _grid_markdown(table, "Neighbours: ADE with the neighbours / ADE predicted alone / Col-I (% of "
                          "trajectories)", order, cell)


def separated_markdown(table: pd.DataFrame) -> str:
    """'Col-I / ADE before -> after' the separation step: what pushing predicted people apart buys and costs,
    for the model and for the baselines (the same step on constant velocity: how much of a Col-I figure any
    post-process reaches)."""
    if table.empty or table["col_pred_separated"].isna().all():
        return ""
    order = [m for m in MODEL_ORDER if m in set(table["model"])] + sorted(set(table["model"]) - set(MODEL_ORDER))
    order = [m for m in order if table[table["model"] == m]["col_pred_separated"].notna().any()]

    def cell(r: pd.Series, model: str) -> str:
        if r["col_pred_separated"] != r["col_pred_separated"]:
            return "-"
        return (f"{100 * r['col_pred']:.1f} -> {100 * r['col_pred_separated']:.1f} % / "
                f"{r['ade']:.3f} -> {r['ade_separated']:.3f}")

    return _grid_markdown(table, "Separation step (eval.separation): Col-I before -> after / ADE before -> after "
                          "(m); every other table is the rollout's own", order, cell)


PER_TYPE_KEYS = ("n", "ade", "fde", "ade_alone", "fde_alone", "col_pred", "col_gt")


def collect_per_type(sweep_dir: Sources) -> pd.DataFrame:
    """One row per (run, TrajNet++ category) of every metrics.json with ``per_type``; each category's baselines
    once per fold (deterministic: the same in every run of a fold)."""
    rows: list[dict[str, Any]] = []
    seen: set[tuple[str, str, str]] = set()
    for path, record in read_records(sweep_dir):
        label = model_label(record["model"], record.get("fusion"), record.get("recipe"), scorer_label(record),
                            record.get("modes"), variant_tags(record))
        for category, entry in (record.get("per_type") or {}).items():
            base = {"fold": fold_key(record), "category": category, "source": str(path)}
            rows.append(base | {"model": label, "seed": record["seed"]} | {k: entry.get(k) for k in PER_TYPE_KEYS})
            for name, figures in (entry.get("baselines") or {}).items():
                if (fold_key(record), name, category) in seen:
                    continue
                seen.add((fold_key(record), name, category))
                rows.append(base | {"model": model_label(name, None), "seed": 0}
                            | {k: figures.get(k) for k in PER_TYPE_KEYS}
                            | {"ade_alone": figures.get("ade"), "fde_alone": figures.get("fde")})
    return pd.DataFrame(rows)


def per_type_table(per_type: pd.DataFrame) -> pd.DataFrame:
    """Per category, fold and model the mean over seeds of :data:`PER_TYPE_KEYS`, and per category and model
    the average over the folds where the category has pedestrians (``n_folds`` says how many: ETH, for one, has
    no collision-avoiding walker)."""
    parts = []
    for category in dict.fromkeys(per_type["category"]):
        table = fold_means(per_type[per_type["category"] == category], PER_TYPE_KEYS)
        if table.empty:
            continue
        folds = table[table["scene"] != "AVG"]
        averages = [{"scene": "AVG", "model": model, **part[list(PER_TYPE_KEYS)].mean(skipna=True).to_dict(),
                     "n_seeds": int(part["n_seeds"].min()), "n_folds": int(part["ade"].notna().sum())}
                    for model, part in folds.groupby("model", sort=False)]
        parts.append(pd.concat([folds, pd.DataFrame(averages)], ignore_index=True).assign(category=category))
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def per_type_markdown(table: pd.DataFrame) -> str:
    """The five-fold averages, a row per category: 'ADE / ADE alone / Col-I % / Col-II %' per model."""
    avg = table[table["scene"] == "AVG"]
    if avg.empty:
        return ""
    models = [m for m in MODEL_ORDER if m in set(avg["model"])] + sorted(set(avg["model"]) - set(MODEL_ORDER))
    lines = ["### TrajNet++ categories, fold means: ADE / ADE alone (m) / Col-I / Col-II (% of pedestrians)",
             "", "| category | folds | n (fold mean) | " + " | ".join(models) + " |", "|---" * (len(models) + 3) + "|"]
    for category, part in avg.groupby("category", sort=False):
        cells = []
        for model in models:
            r = part[part["model"] == model]
            if r.empty or r["ade"].isna().all():
                cells.append("-")
                continue
            r = r.iloc[0]
            cells.append(f"{r['ade']:.3f} / {r['ade_alone']:.3f} / {100 * r['col_pred']:.1f} / {100 * r['col_gt']:.1f}")
        lines.append(f"| {category} | {int(part['n_folds'].max())} | {part['n'].max():.0f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _mean_std(values: pd.Series) -> tuple[float, float, int]:
    clean = values.dropna().astype(float)
    if clean.empty:
        return math.nan, math.nan, 0
    std = float(clean.std(ddof=1)) if len(clean) > 1 else 0.0
    return float(clean.mean()), std, len(clean)


def summarise(runs: pd.DataFrame, metric_pair: tuple[str, str] = ("ade", "fde")) -> dict[str, pd.DataFrame]:
    """Mean and std over seeds for the five folds and for the paper's six rows, plus their averages."""
    ade_key, fde_key = metric_pair
    present = set(runs["model"]) - {GROUND_TRUTH}
    models = [m for m in MODEL_ORDER if m in present] + sorted(present - set(MODEL_ORDER))
    tables: dict[str, pd.DataFrame] = {}

    def build(row_specs: list[tuple[str, str, str | None]], average: bool = True) -> pd.DataFrame:
        records = []
        for label, fold, stem in row_specs:
            sel = runs[(runs["fold"] == fold) & (runs["file"].isna() if stem is None else runs["file"] == stem)]
            for model in models:
                part = sel[sel["model"] == model]
                if part.empty:
                    continue
                ade_mean, ade_std, n = _mean_std(part[ade_key])
                fde_mean, fde_std, _ = _mean_std(part[fde_key])
                records.append(
                    {"scene": label, "model": model, "ade_mean": ade_mean, "ade_std": ade_std,
                     "fde_mean": fde_mean, "fde_std": fde_std, "n_seeds": n}
                )
        table = pd.DataFrame(records)
        if table.empty or not average:
            return table
        # Average over scenes of the per-scene means (the literature's AVG column); a model missing a
        # scene gets no average rather than a misleading one.
        n_scenes = len(row_specs)
        for model in models:
            part = table[table["model"] == model]
            if len(part) == n_scenes:
                table = pd.concat(
                    [table, pd.DataFrame([{
                        "scene": "AVG", "model": model,
                        "ade_mean": part["ade_mean"].mean(), "ade_std": part["ade_std"].mean(),
                        "fde_mean": part["fde_mean"].mean(), "fde_std": part["fde_std"].mean(),
                        "n_seeds": int(part["n_seeds"].min()),
                    }])],
                    ignore_index=True,
                )
        return table

    folds_present = ordered_fold_keys(set(runs["fold"]))
    tables["folds"] = build([(fold_label(f), f, None) for f in folds_present], average=_one_dataset(folds_present))
    paper_rows = [spec for spec in PAPER_ROWS if spec[1] in folds_present]
    tables["paper_rows"] = build(paper_rows)
    return tables


def _grid_markdown(table: pd.DataFrame, title: str, models: list[str], cell) -> str:
    """Scenes as rows, ``models`` as columns; ``cell(row, model)`` formats one table row ("-" if absent)."""
    lines = [f"### {title}", "", "| scene | " + " | ".join(models) + " |", "|---" * (len(models) + 1) + "|"]
    for scene in dict.fromkeys(table["scene"]):
        cells = []
        for model in models:
            row = table[(table["scene"] == scene) & (table["model"] == model)]
            cells.append("-" if row.empty else cell(row.iloc[0], model))
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    lines.append("")
    return "\n".join(lines)


def to_markdown(table: pd.DataFrame, title: str) -> str:
    """Scenes as rows, models as columns, each cell 'ADE / FDE' with +- std over seeds."""
    if table.empty:
        return f"### {title}\n\n(no runs)\n"

    def cell(r: pd.Series, model: str) -> str:
        if not r["n_seeds"] or r.ade_mean != r.ade_mean:  # e.g. best-of-20 of a deterministic baseline
            return "-"
        if r["n_seeds"] > 1:
            return f"{r.ade_mean:.2f}±{r.ade_std:.2f} / {r.fde_mean:.2f}±{r.fde_std:.2f}"
        return f"{r.ade_mean:.2f} / {r.fde_mean:.2f}"

    return _grid_markdown(table, title, list(dict.fromkeys(table["model"])), cell)


def plot_comparison(table: pd.DataFrame, path: Path, title: str) -> None:
    """Grouped bars of ADE and FDE per scene and model, with std over seeds as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    if table.empty:
        return
    models = list(dict.fromkeys(table["model"]))
    scenes = list(dict.fromkeys(table["scene"]))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    width = 0.8 / len(models)
    x = np.arange(len(scenes))
    for ax, metric in zip(axes, ("ade", "fde")):
        for k, model in enumerate(models):
            part = table[table["model"] == model].set_index("scene").reindex(scenes)
            ax.bar(x + k * width, part[f"{metric}_mean"], width, yerr=part[f"{metric}_std"], label=model)
        ax.set_xticks(x + width * (len(models) - 1) / 2, scenes)
        ax.set_ylabel(f"{metric.upper()} (m)")
        ax.set_title(f"{title}: {metric.upper()}")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def stage2_sections(sweep_dir: Sources, out_dir: Path, written: dict[str, Path]) -> list[str]:
    """The stage 2 tables and plots (five folds and the paper's six rows, deterministic and best-of-20)."""
    runs = collect_runs(sweep_dir)
    runs.to_csv(out_dir / "runs.csv", index=False)
    written["runs"] = out_dir / "runs.csv"
    sections = ["ADE / FDE in meters; deterministic rollout (Gaussian mean); mean ± std over seeds.", ""]
    neighbours = neighbour_table(runs)
    if not neighbours.empty and neighbours["col_pred"].notna().any():
        neighbours.to_csv(out_dir / "results_neighbours.csv", index=False)
        written["neighbours"] = out_dir / "results_neighbours.csv"
        sections.append(neighbour_markdown(neighbours))
    separated = fold_means(runs, SEPARATED_KEYS)
    if not separated.empty and separated["col_pred_separated"].notna().any():
        separated.to_csv(out_dir / "results_separated.csv", index=False)
        written["separated"] = out_dir / "results_separated.csv"
        sections.append(separated_markdown(separated))
    per_type = collect_per_type(sweep_dir)
    if not per_type.empty:
        table = per_type_table(per_type)
        table.to_csv(out_dir / "results_per_type.csv", index=False)
        written["per_type"] = out_dir / "results_per_type.csv"
        sections.append(per_type_markdown(table))
    rules = sorted(set(runs["best_of"].dropna())) if "best_of" in runs else []
    rule = {"pedestrian": "per pedestrian: each trajectory its best of the 20 samples",
            "scene": "per scene: one of the 20 samples for a whole window, the best summed over its pedestrians"}
    best_note = "best-of-20 (" + ("; ".join(rule[r] for r in rules) if rules else
                                  "minimum over the 20 samples for each trajectory") + ")"
    samples_table = fold_means(runs, SAMPLE_KEYS)
    if not samples_table.empty and samples_table["kde_nll"].notna().any():
        samples_table.to_csv(out_dir / "results_samples.csv", index=False)
        written["samples"] = out_dir / "results_samples.csv"
        sections.append(sample_markdown(samples_table))
    for metric_pair, suffix, note in (
        (("ade", "fde"), "", "deterministic"),
        (("ade_best_of_20", "fde_best_of_20"), "_best_of_20", best_note),
    ):
        tables = summarise(runs, metric_pair)
        for name, title in (("folds", "Five leave-one-scene-out folds"),
                            ("paper_rows", "The paper's six-row layout (UNIV1 = students001, UNIV3 = students003)")):
            table = tables[name]
            if table.empty or table.dropna(subset=["ade_mean"]).empty:  # no fold of recorded people (paper rows)
                continue
            csv_path = out_dir / f"results_{name}{suffix}.csv"
            table.to_csv(csv_path, index=False)
            written[f"{name}{suffix}"] = csv_path
            sections.append(to_markdown(table, f"{title}, {note}"))
            plot_path = out_dir / f"comparison_{name}{suffix}.png"
            plot_comparison(table, plot_path, f"{title.split(' (')[0]} ({note.split(' (')[0]})")
            written[f"plot_{name}{suffix}"] = plot_path
    return sections
