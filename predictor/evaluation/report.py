"""Stage 2 results tables (markdown + CSV) and plots from run folders or runs tables (``results/<study>/runs.jsonl``,
a row per run: its metrics.json plus what the tables need), and the runs tables themselves. Baselines come from
dedicated runs when the sweep has them, else from the ``baselines`` block of the Social-LSTM runs' same windows."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from attention_rl.report import (Row, check_keys, check_stage1_row, csv_rows, hydra_saved, is_stage1_row, pyplot,
                                 read_metrics, relative_run, save_figure, stage1_row, table_lines, write_csv)
from predictor.evaluation.simulated import simulated_dataset
from predictor.evaluation.study import FOLDS, scorer_label, variant_tags

# the paper's six-row table: UNIV split into its two recordings (per-file entries of the univ fold)
PAPER_ROWS = [("ETH", "eth", None), ("HOTEL", "hotel", None), ("ZARA1", "zara1", None), ("ZARA2", "zara2", None),
              ("UNIV1", "univ", "students001"), ("UNIV3", "univ", "students003")]
BASELINE_LABELS = {"constant_velocity": "Constant velocity", "sampled_constant_velocity": "Sampled constant velocity",
                   "linear": "Linear"}
MODEL_ORDER = [  # the tables' columns: these first, the others by name
    *BASELINE_LABELS.values(), "Social-LSTM", "Attention-Social-LSTM (embed)",
    "Attention-Social-LSTM (weighted)", "Attention-Social-LSTM (embed) [random scorer]", "Social-LSTM [improved]",
    "Attention-Social-LSTM (embed) [improved]", "Attention-Social-LSTM (weighted) [improved]",
    "Attention-Social-LSTM (embed) [improved, random scorer]",
    "Attention-Social-LSTM (embed) [improved, distance scorer]", "Attention-Social-LSTM (embed) [improved, nearest-5]",
]
GROUND_TRUTH = "Ground truth"  # only its Col-I: how often the recorded people come within 0.2 m
REQUIRED_KEYS = ("fold", "model", "seed", "ade", "fde", "per_file")
# what a row adds to its metrics.json (variant tags stored, so tags of options since removed survive)
ROW_KEYS = ("run", "variant_tags", "overrides", "command", "history", "val_ade", "val_fde", "val_col")
TABLE_SUFFIX = ".jsonl"
Sources = Path | Sequence[Path]  # run folders' directories and/or runs tables, read as one
# runs.csv's figures of a run, in its column order, and of its per-file rows
RUN_FIGURES = ("ade", "fde", "ade_best_of_20", "fde_best_of_20", "ade_alone", "fde_alone", "col_pred", "kde_nll",
               "ade_sample_mean", "best_of", "n_trajectories")
FILE_FIGURES = ("ade_best_of_20", "fde_best_of_20", "n_trajectories")
NEIGHBOUR_KEYS = ("ade", "ade_alone", "fde", "fde_alone", "col_pred")
SEPARATED_FIGURES = ("ade", "fde", "col_pred", "col_gt", "moved_m")  # metrics.json's `separated`
SEPARATED_KEYS = ("ade", "col_pred", *(f"{key}_separated" for key in SEPARATED_FIGURES))
SAMPLE_KEYS = ("kde_nll", "ade_sample_mean")
PER_TYPE_KEYS = ("n", "ade", "fde", "ade_alone", "fde_alone", "col_pred", "col_gt")
SUMMARY_FIGURES = ("ade_mean", "ade_std", "fde_mean", "fde_std")


class ReportError(ValueError):
    """A run that cannot be used, named by its path (a user error: pipelines.cli answers it in one line)."""


def fold_key(record: dict[str, Any]) -> str:
    """A run's test set: its fold on recorded people, ``<fold>@<solver>`` on simulated crowds, ``<fold>@eth
    original`` where ETH's files were BIWI's annotation (never pooled with Social GAN's)."""
    dataset = simulated_dataset(record)
    if dataset is None and record.get("eth_version") == "original":
        dataset = "eth original"
    return record["fold"] if dataset is None else f"{record['fold']}@{dataset}"


def fold_label(key: str) -> str:
    """``ETH`` for a real fold, ``ETH (orca)`` for a simulated one."""
    fold, _, dataset = key.partition("@")
    return f"{fold.upper()} ({dataset})" if dataset else fold.upper()


def ordered_fold_keys(keys: Any) -> list[str]:
    """The keys of the five folds, in the folds' order, then by dataset."""
    present = {k for k in keys if isinstance(k, str) and k.partition("@")[0] in FOLDS}
    return sorted(present, key=lambda k: (FOLDS.index(k.partition("@")[0]), k.partition("@")[2]))


def _one_dataset(keys: list[str]) -> bool:
    """Whether the fold keys are all of one kind (recorded people, or one simulator): only then is AVG a mean."""
    return len({k.partition("@")[2] for k in keys}) <= 1


def ordered_models(models: set[str], known: Sequence[str] = MODEL_ORDER) -> list[str]:
    order = [m for m in known if m in models]
    return order + sorted(models - set(order))


def model_label(model: str, fusion: str | None, recipe: str | None = None, scorer: str | None = None,
                modes: dict[str, Any] | None = None, variant: list[str] | None = None) -> str:
    """One display name per variant, so that its seeds pool; runs without a recipe are the paper's."""
    if model in BASELINE_LABELS:
        return BASELINE_LABELS[model]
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


def _record_label(record: Row) -> str:
    return model_label(record["model"], record.get("fusion"), record.get("recipe"), scorer_label(record),
                       record.get("modes"), variant_tags(record))


def _check_stage2(record: Any, where: str) -> Row:
    return check_keys(record, REQUIRED_KEYS, where, ReportError)


def run_row(metrics_json: Path, root: Path) -> Row:
    """A run folder as a row: its metrics.json plus :data:`ROW_KEYS` (the kept epoch's validation figures are None
    without a history, e.g. for a run evaluated from a checkpoint alone)."""
    record = read_metrics(metrics_json, _check_stage2, ReportError)
    folder = Path(metrics_json).parent
    row: Row = {"run": relative_run(folder, root), **record, "variant_tags": variant_tags(record),
                "overrides": hydra_saved(folder, "overrides")}
    history = folder / "metrics.csv"
    if history.is_file():
        row["history"] = csv_rows(history)
        best = record.get("best_epoch")
        kept = [entry for entry in row["history"] if best is not None and entry.get("epoch") == int(best)]
        row |= {key: kept[-1].get(key) if kept else None for key in ("val_ade", "val_fde", "val_col")}
    return row


def run_record(row: Row) -> dict[str, Any]:
    return {key: value for key, value in row.items() if key not in ROW_KEYS}


def rows_of_directory(sweep_dir: Path, root: Path | None = None) -> list[Row]:
    """Every run below ``sweep_dir`` as a row; ``run`` relative to ``root``, or the directory's parent outside it."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise ReportError(f"{sweep_dir}: not a directory or a runs table (*{TABLE_SUFFIX})")
    root = Path(root) if root is not None else sweep_dir.parent
    if not sweep_dir.resolve().is_relative_to(root.resolve()):
        root = sweep_dir.parent
    rows = [run_row(path, root) for path in sorted(sweep_dir.rglob("metrics.json"))]
    return rows + [stage1_row(path, root) for path in sorted(sweep_dir.rglob("stage1_metrics.json"))]


def read_table(path: Path) -> list[Row]:
    path = Path(path)
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            row = json.loads(line)
        except json.JSONDecodeError as error:
            raise ReportError(f"{where}: not a JSON object ({error.msg} at column {error.colno})") from error
        if isinstance(row, dict) and "run" not in row:
            raise ReportError(f"{where}: no 'run' key (each row names the run folder it was made from)")
        is_stage1 = isinstance(row, dict) and is_stage1_row(row)
        rows.append(check_stage1_row(row, where) if is_stage1 else _check_stage2(row, where))
    if not rows:
        raise ReportError(f"{path}: the runs table is empty")
    return rows


def write_table(rows: list[Row], path: Path) -> int:
    """Merge ``rows`` into the runs table (a row replaces the one of its run); how many are new."""
    path = Path(path)
    merged = {row["run"]: row for row in (read_table(path) if path.is_file() else [])}
    new = sum(row["run"] not in merged for row in rows)
    merged |= {row["run"]: row for row in rows}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text("".join(json.dumps(merged[key]) + "\n" for key in sorted(merged)))
    tmp.replace(path)
    return new


def load_rows(sources: Sources, select: Sequence[str] = ()) -> list[Row]:
    """The rows of every source whose ``run`` starts with one of ``select`` (if given), each run once."""
    paths = [Path(sources)] if isinstance(sources, (str, Path)) else [Path(s) for s in sources]
    rows: list[Row] = []
    for path in paths:
        if path.suffix == TABLE_SUFFIX and not path.is_dir():
            rows += read_table(path)
        else:
            rows += rows_of_directory(path)
    if select:
        rows = [row for row in rows if str(row["run"]).startswith(tuple(select))]
    seen: set[str] = set()
    for row in rows:
        if row["run"] in seen:
            raise ReportError(f"{', '.join(map(str, paths))}: the run {row['run']!r} is there twice")
        seen.add(row["run"])
    return rows


def read_records(source: Sources | list[Row]) -> list[Row]:
    given = isinstance(source, list) and all(isinstance(r, dict) for r in source)
    rows = [row for row in (source if given else load_rows(source)) if not is_stage1_row(row)]
    if not rows:
        where = "the rows given" if isinstance(source, list) else source
        raise ReportError(f"{where}: no metrics.json (a stage 2 run) found below this directory or in this table")
    return rows


def collect_runs(source: Sources | list[Row]) -> pd.DataFrame:
    """A row per run and scene: the fold's (``file`` None) and each file's."""
    rows: list[dict[str, Any]] = []
    records = read_records(source)
    dedicated = {(fold_key(r), r["model"]) for r in records if r["model"] in ("constant_velocity", "linear")}

    def add(record: dict[str, Any], label: str, source: str) -> None:
        base = {"fold": fold_key(record), "model": label, "seed": record["seed"], "source": str(source)}
        separated = record.get("separated") or {}
        rows.append(base | {"file": None} | {key: record.get(key) for key in RUN_FIGURES}
                    | {f"{key}_separated": separated.get(key) for key in SEPARATED_FIGURES})
        for stem, entry in record.get("per_file", {}).items():
            rows.append(base | {"file": stem, "ade": entry["ade"], "fde": entry["fde"]}
                        | {key: entry.get(key) for key in FILE_FIGURES})

    seen: set[tuple[str, str]] = set()
    records.sort(key=lambda record: record.get("col_gt") is None)  # newer records' baselines are complete
    for record in records:
        fold, path = fold_key(record), record["run"]
        add(record, _record_label(record), path)
        for name, baseline in (record.get("baselines") or {}).items():
            # deterministic baselines are the same in every seed and variant: once per fold
            if (fold, name) in dedicated or (fold, name) in seen:
                continue
            seen.add((fold, name))
            # a baseline predicts each pedestrian on its own: alone = with the others
            add({"ade_alone": baseline.get("ade"), "fde_alone": baseline.get("fde")} | baseline
                | {"fold": fold, "model": name, "seed": 0}, model_label(name, None), path)
        if record.get("col_gt") is not None and (fold, GROUND_TRUTH) not in seen:
            seen.add((fold, GROUND_TRUTH))
            rows.append({"fold": fold, "model": GROUND_TRUTH, "seed": 0, "source": str(path), "file": None,
                         "col_pred": record["col_gt"]})
    return pd.DataFrame(rows)


def fold_means(runs: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """Per fold and model the mean over seeds of ``keys``; AVG for a model with every fold."""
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
    table = fold_means(runs, NEIGHBOUR_KEYS)
    return table[table["model"] != "Sampled constant velocity"] if not table.empty else table  # samples only


def _grid_markdown(table: pd.DataFrame, title: str, models: list[str],
                   cell: Callable[[pd.Series, str], str]) -> str:
    rows = []
    for scene in dict.fromkeys(table["scene"]):
        cells = [str(scene)]
        for model in models:
            row = table[(table["scene"] == scene) & (table["model"] == model)]
            cells.append("-" if row.empty else cell(row.iloc[0], model))
        rows.append(cells)
    return "\n".join([f"### {title}", "", *table_lines(["scene", *models], rows), ""])


def _figure_markdown(table: pd.DataFrame, figure: str, title: str, cell: Callable[[pd.Series], str]) -> str:
    """A grid of the models that have ``figure``; "-" where a row lacks it."""
    models = [m for m in ordered_models(set(table["model"])) if table[table["model"] == m][figure].notna().any()]
    return _grid_markdown(table, title, models, lambda r, model: "-" if r[figure] != r[figure] else cell(r))


def sample_markdown(table: pd.DataFrame) -> str:
    """How likely the truth is under the samples, and whether a sampler runs away."""
    return _figure_markdown(table, "kde_nll", "Samples: KDE-NLL (nats, lower is better) / mean ADE over the "
                            "samples (m)", lambda r: f"{r['kde_nll']:.2f} / {r['ade_sample_mean']:.2f}")


def separated_markdown(table: pd.DataFrame) -> str:
    """What pushing predicted people apart buys and costs, for the model and for the baselines."""
    def cell(r: pd.Series) -> str:
        return (f"{100 * r['col_pred']:.1f} -> {100 * r['col_pred_separated']:.1f} % / "
                f"{r['ade']:.3f} -> {r['ade_separated']:.3f}")

    return _figure_markdown(table, "col_pred_separated", "Separation step (eval.separation): Col-I before -> after "
                            "/ ADE before -> after (m); every other table is the rollout's own", cell)


def neighbour_markdown(table: pd.DataFrame) -> str:
    """What the neighbours are worth, and how often predictions collide."""
    def num(value: float, fmt: str, scale: float = 1.0) -> str:
        return "-" if value is None or value != value else format(scale * value, fmt)

    def cell(r: pd.Series, model: str) -> str:
        col = num(r["col_pred"], ".1f", 100.0)
        return col if model == GROUND_TRUTH else f"{num(r['ade'], '.3f')} / {num(r['ade_alone'], '.3f')} / {col}"

    models = ordered_models(set(table["model"]), [*MODEL_ORDER, GROUND_TRUTH])
    return _grid_markdown(table, "Neighbours: ADE with the neighbours / ADE predicted alone / Col-I (% of "
                          "trajectories)", models, cell)


def collect_per_type(source: Sources | list[Row]) -> pd.DataFrame:
    """A row per run and TrajNet++ category; the baselines once per fold (the same in every run)."""
    rows: list[dict[str, Any]] = []
    seen: set[tuple[str, str, str]] = set()
    for record in read_records(source):
        fold, label = fold_key(record), _record_label(record)
        for category, entry in (record.get("per_type") or {}).items():
            base = {"fold": fold, "category": category, "source": str(record["run"])}
            rows.append(base | {"model": label, "seed": record["seed"]} | {k: entry.get(k) for k in PER_TYPE_KEYS})
            for name, figures in (entry.get("baselines") or {}).items():
                if (fold, name, category) in seen:
                    continue
                seen.add((fold, name, category))
                rows.append(base | {"model": model_label(name, None), "seed": 0}
                            | {k: figures.get(k) for k in PER_TYPE_KEYS}
                            | {"ade_alone": figures.get("ade"), "fde_alone": figures.get("fde")})
    return pd.DataFrame(rows)


def per_type_table(per_type: pd.DataFrame) -> pd.DataFrame:
    """Per category the fold means and their average over the folds where the category has pedestrians
    (``n_folds``: ETH, for one, has no collision-avoiding walker)."""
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
    avg = table[table["scene"] == "AVG"]
    models = ordered_models(set(avg["model"]))
    rows = []
    for category, part in avg.groupby("category", sort=False):
        cells = [str(category), str(int(part["n_folds"].max())), f"{part['n'].max():.0f}"]
        for model in models:
            r = part[part["model"] == model]
            if r.empty or r["ade"].isna().all():
                cells.append("-")
                continue
            r = r.iloc[0]
            cells.append(f"{r['ade']:.3f} / {r['ade_alone']:.3f} / {100 * r['col_pred']:.1f} / {100 * r['col_gt']:.1f}")
        rows.append(cells)
    title = "### TrajNet++ categories, fold means: ADE / ADE alone (m) / Col-I / Col-II (% of pedestrians)"
    return "\n".join([title, "", *table_lines(["category", "folds", "n (fold mean)", *models], rows)]) + "\n"


def _mean_std(values: pd.Series) -> tuple[float, float, int]:
    clean = values.dropna().astype(float)
    if clean.empty:
        return math.nan, math.nan, 0
    std = float(clean.std(ddof=1)) if len(clean) > 1 else 0.0
    return float(clean.mean()), std, len(clean)


def summarise(runs: pd.DataFrame, metric_pair: tuple[str, str] = ("ade", "fde")) -> dict[str, pd.DataFrame]:
    models = ordered_models(set(runs["model"]) - {GROUND_TRUTH})

    def build(row_specs: list[tuple[str, str, str | None]], average: bool = True) -> pd.DataFrame:
        records = []
        for label, fold, stem in row_specs:
            sel = runs[(runs["fold"] == fold) & (runs["file"].isna() if stem is None else runs["file"] == stem)]
            for model in models:
                part = sel[sel["model"] == model]
                if part.empty:
                    continue
                ade_mean, ade_std, n = _mean_std(part[metric_pair[0]])
                fde_mean, fde_std, _ = _mean_std(part[metric_pair[1]])
                records.append({"scene": label, "model": model, "ade_mean": ade_mean, "ade_std": ade_std,
                                "fde_mean": fde_mean, "fde_std": fde_std, "n_seeds": n})
        table = pd.DataFrame(records)
        if table.empty or not average:
            return table
        # the literature's AVG: the mean of the per-scene means; a model missing a scene gets none
        averages = []
        for model in models:
            part = table[table["model"] == model]
            if len(part) == len(row_specs):
                averages.append({"scene": "AVG", "model": model, **{key: part[key].mean() for key in SUMMARY_FIGURES},
                                 "n_seeds": int(part["n_seeds"].min())})
        return pd.concat([table, pd.DataFrame(averages)], ignore_index=True) if averages else table

    folds_present = ordered_fold_keys(set(runs["fold"]))
    return {"folds": build([(fold_label(f), f, None) for f in folds_present], average=_one_dataset(folds_present)),
            "paper_rows": build([spec for spec in PAPER_ROWS if spec[1] in folds_present])}


def to_markdown(table: pd.DataFrame, title: str) -> str:
    def cell(r: pd.Series, model: str) -> str:
        if not r["n_seeds"] or r.ade_mean != r.ade_mean:  # e.g. best-of-20 of a deterministic baseline
            return "-"
        if r["n_seeds"] > 1:
            return f"{r.ade_mean:.2f}±{r.ade_std:.2f} / {r.fde_mean:.2f}±{r.fde_std:.2f}"
        return f"{r.ade_mean:.2f} / {r.fde_mean:.2f}"

    return _grid_markdown(table, title, list(dict.fromkeys(table["model"])), cell)


def plot_comparison(table: pd.DataFrame, path: Path, title: str) -> None:
    """Grouped bars of ADE and FDE per scene and model, with std over seeds as error bars."""
    import numpy as np

    models = list(dict.fromkeys(table["model"]))
    scenes = list(dict.fromkeys(table["scene"]))
    fig, axes = pyplot().subplots(1, 2, figsize=(12, 4))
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
    save_figure(fig, path, dpi=120)


def stage2_sections(rows: list[Row], out_dir: Path, written: dict[str, Path], plots: bool = True) -> list[str]:
    runs = collect_runs(rows)
    write_csv(runs, out_dir / "runs.csv", written, "runs")
    sections = ["ADE / FDE in meters; deterministic rollout (Gaussian mean); mean ± std over seeds.", ""]

    def add(table: pd.DataFrame, key: str, figure: str, markdown: Callable[[pd.DataFrame], str]) -> None:
        if not table.empty and table[figure].notna().any():
            write_csv(table, out_dir / f"results_{key}.csv", written, key)
            sections.append(markdown(table))

    add(neighbour_table(runs), "neighbours", "col_pred", neighbour_markdown)
    add(fold_means(runs, SEPARATED_KEYS), "separated", "col_pred_separated", separated_markdown)
    per_type = collect_per_type(rows)
    if not per_type.empty:
        table = per_type_table(per_type)
        write_csv(table, out_dir / "results_per_type.csv", written, "per_type")
        sections.append(per_type_markdown(table))
    rules = sorted(set(runs["best_of"].dropna())) if "best_of" in runs else []
    rule = {"pedestrian": "per pedestrian: each trajectory its best of the 20 samples",
            "scene": "per scene: one of the 20 samples for a whole window, the best summed over its pedestrians"}
    best_note = "best-of-20 (" + ("; ".join(rule[r] for r in rules) if rules else
                                  "minimum over the 20 samples for each trajectory") + ")"
    add(fold_means(runs, SAMPLE_KEYS), "samples", "kde_nll", sample_markdown)
    for metric_pair, suffix, note in ((("ade", "fde"), "", "deterministic"),
                                      (("ade_best_of_20", "fde_best_of_20"), "_best_of_20", best_note)):
        tables = summarise(runs, metric_pair)
        for name, title in (("folds", "Five leave-one-scene-out folds"),
                            ("paper_rows", "The paper's six-row layout (UNIV1 = students001, UNIV3 = students003)")):
            table = tables[name]
            if table.empty or table.dropna(subset=["ade_mean"]).empty:  # no fold of recorded people (paper rows)
                continue
            write_csv(table, out_dir / f"results_{name}{suffix}.csv", written, f"{name}{suffix}")
            sections.append(to_markdown(table, f"{title}, {note}"))
            if plots:
                plot_path = out_dir / f"comparison_{name}{suffix}.png"
                plot_comparison(table, plot_path, f"{title.split(' (')[0]} ({note.split(' (')[0]})")
                written[f"plot_{name}{suffix}"] = plot_path
    return sections
