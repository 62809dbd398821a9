"""The attention study: does RL attention help prediction? One CSV row per run and paired differences.

A comparison pairs two variants trained on the same fold with the same seed, so that a pair's difference removes
what the fold and the seed give both; the five-fold average per seed is how the paper's -6.2 % ADE is computed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from attention_rl.report import pyplot, save_figure, table_lines, write_csv

STUDY_KEYS = ["recipe", "variant", "fold", "fusion", "scorer", "seed"]  # one run per key
# *_interacting: the run's TrajNet++ Type III pedestrians (NaN without per_type); val_*: the kept epoch's validation
STUDY_FIGURES = ["ade", "fde", "ade_best_of_20", "fde_best_of_20", "ade_alone", "fde_alone", "col_pred",
                 "ade_interacting", "fde_interacting", "ade_interacting_alone", "val_ade", "val_fde", "val_col"]
STUDY_COLUMNS = STUDY_KEYS + STUDY_FIGURES
FOLDS = ["eth", "hotel", "univ", "zara1", "zara2"]
PAPER_CHANGE_PCT = {"ade": -6.2, "fde": -6.3}  # the paper's attention vs Social-LSTM, five-fold average
# (name, treatment (fusion, scorer[, tag its variant adds]), control (fusion, scorer))
COMPARISONS = [
    ("embed - none", ("embed", "default"), ("none", "default")),
    ("embed - random scorer", ("embed", "default"), ("embed", "random")),
    ("embed - distance", ("embed", "default"), ("embed", "distance")),
    ("weighted - none", ("weighted", "default"), ("none", "default")),
    ("embed nearest-5 - none", ("embed", "default+nearest5"), ("none", "default")),
    ("embed nearest-5 - embed", ("embed", "default+nearest5"), ("embed", "default")),
    ("embed nearest-5 - random scorer nearest-5", ("embed", "default+nearest5"), ("embed", "random+nearest5")),
    ("real_crowds nearest-5 - random scorer nearest-5", ("embed", "real_crowds+nearest5"),
     ("embed", "random+nearest5")),
    ("real_crowds nearest-5 - embed nearest-5", ("embed", "real_crowds+nearest5"), ("embed", "default+nearest5")),
    ("real_crowds nearest-5 - none", ("embed", "real_crowds+nearest5"), ("none", "default")),
    ("crowd nearest-5 - none", ("crowd", "default+nearest5"), ("none", "default")),
    ("crowd nearest-5 - embed nearest-5", ("crowd", "default+nearest5"), ("embed", "default+nearest5")),
    ("crowd nearest-5 - random scorer nearest-5", ("crowd", "default+nearest5"), ("crowd", "random+nearest5")),
    ("crowd finetuned - embed nearest-5", ("crowd", "default+nearest5", "finetuned"), ("embed", "default+nearest5")),
    ("crowd finetuned - none", ("crowd", "default+nearest5", "finetuned"), ("none", "default")),
]
METRICS = ("ade", "fde", "ade_interacting", "col_pred", "val_ade", "val_col")  # the paired differences
# the configs' defaults (conf/predictor/social_lstm.yaml, conf/recipe/improved.yaml): a run that differs is tagged
DEFAULT_GRID_SIDE = 4.0
DEFAULT_HIDDEN = 128
IMPROVED_BATCH_WINDOWS = 16
IMPROVED_EPOCHS = 6
IMPROVED_LR = 0.001


def scorer_label(record: dict[str, Any]) -> str:
    """``default`` (the shipped scorer, and every fusion=none run), ``random``, ``distance``, or another scorer
    file's stem less ``scorer_``; ``+nearest<k>`` when it attended to the k nearest only."""
    if record.get("fusion") in (None, "none"):
        return "default"
    value = str(record.get("scorer") or "default")
    value, plus, limit = value.partition("+")
    if value not in ("default", "random", "distance"):
        value = Path(value).stem
        value = "default" if value == "scorer" else value.removeprefix("scorer_")
    return value + plus + limit


def variant_tags(record: dict[str, Any]) -> list[str]:
    """What a run adds to its recipe: a row's stored tags (they keep those of options since removed), else the
    ones its recorded config implies."""
    if record.get("variant_tags") is not None:
        return [str(tag) for tag in record["variant_tags"]]
    config = record.get("config") or {}
    predictor, train = config.get("predictor") or {}, config.get("train") or {}
    improved = record.get("recipe") == "improved"  # the paper recipe has its own epochs, batch and rate
    tags = ["motion"] if predictor.get("social_motion") else []
    weight = float(train.get("collision_weight") or 0.0)
    tags += [f"collision {weight:g}"] if weight > 0 else []
    epochs, hidden, batch, lr = (train.get("epochs"), predictor.get("hidden_dim"), train.get("batch_windows"),
                                 train.get("lr"))
    tags += [f"{int(epochs)} epochs"] if improved and epochs is not None and int(epochs) != IMPROVED_EPOCHS else []
    tags += [f"hidden {int(hidden)}"] if hidden is not None and int(hidden) != DEFAULT_HIDDEN else []
    tags += [f"batch {int(batch)}"] if improved and batch is not None and int(batch) != IMPROVED_BATCH_WINDOWS else []
    tags += [f"lr {float(lr):g}"] if improved and lr is not None and float(lr) != IMPROVED_LR else []
    # fusion=none reads no scorer, so the recipe's finetune_scorer means nothing there (ModelConfig drops it)
    tags += ["finetuned"] if predictor.get("finetune_scorer") and predictor.get("fusion") != "none" else []
    tags += [f"denoise {int(predictor['denoise_last'])}"] if predictor.get("denoise_last") else []
    side = predictor.get("neighborhood_size")
    return tags + ([f"grid {float(side):g} m"] if side is not None and float(side) != DEFAULT_GRID_SIDE else [])


def variant_label(record: dict[str, Any]) -> str:
    return " + ".join(variant_tags(record)) or "base"


def study_rows(records: list[dict[str, Any]]) -> pd.DataFrame:
    """A row per Social-LSTM run; the variant keeps runs of different mechanisms apart: they are not paired."""
    rows = []
    for r in records:
        if r.get("model") != "social_lstm":
            continue
        interacting = (r.get("per_type") or {}).get("interacting") or {}
        rows.append({"recipe": r.get("recipe") or "paper", "variant": variant_label(r), "fold": r["fold"],
                     "fusion": r.get("fusion") or "none", "scorer": scorer_label(r), "seed": int(r["seed"]),
                     **{k: r.get(k) for k in STUDY_FIGURES if "_interacting" not in k},
                     "ade_interacting": interacting.get("ade"), "fde_interacting": interacting.get("fde"),
                     "ade_interacting_alone": interacting.get("ade_alone")})
    table = pd.DataFrame(rows, columns=STUDY_COLUMNS)
    if table.empty:
        return table
    duplicated = table.duplicated(subset=STUDY_KEYS, keep=False)
    if duplicated.any():
        raise ValueError(f"two runs of the same study cell: {dict(table[duplicated].iloc[0][STUDY_KEYS])}")
    fold_rank = {f: k for k, f in enumerate(FOLDS)}
    return (table.assign(_fold=table["fold"].map(lambda f: fold_rank.get(f, len(FOLDS))))
            .sort_values(["recipe", "variant", "fusion", "scorer", "_fold", "seed"]).drop(columns="_fold")
            .reset_index(drop=True))


def paired_interval(diffs: np.ndarray) -> tuple[float, float, float, float]:
    """(mean, low, high, two-sided p) of the paired t test at 95 %; NaN interval and p for fewer than two pairs."""
    from scipy import stats

    d = np.asarray(diffs, dtype=float)
    n = len(d)
    if n == 0:
        return math.nan, math.nan, math.nan, math.nan
    mean = float(d.mean())
    if n < 2:
        return mean, math.nan, math.nan, math.nan
    se = float(d.std(ddof=1)) / math.sqrt(n)
    if se == 0.0:
        return mean, mean, mean, 0.0 if mean != 0.0 else 1.0
    half = float(stats.t.ppf(0.975, n - 1)) * se
    p = float(2.0 * stats.t.sf(abs(mean) / se, n - 1))
    return mean, mean - half, mean + half, p


def _variant(rows: pd.DataFrame, fusion: str, scorer: str) -> pd.DataFrame:
    return rows[(rows["fusion"] == fusion) & (rows["scorer"] == scorer)].set_index(["fold", "seed"])


def _scoped_records(t: pd.DataFrame, c: pd.DataFrame, head: dict[str, Any]) -> list[dict[str, Any]]:
    """Paired records over all pairs, per fold and for the five-fold average of each seed with all five."""
    both = t.index.intersection(c.index)
    if len(both) == 0:
        return []
    t, c = t.loc[both], c.loc[both]
    scopes: list[tuple[str, pd.DataFrame, pd.DataFrame]] = [("all", t, c)]
    for fold in [f for f in FOLDS if f in set(both.get_level_values("fold"))]:
        scopes.append((fold, t.xs(fold, level="fold", drop_level=False), c.xs(fold, level="fold", drop_level=False)))
    seeds = sorted(s for s in set(both.get_level_values("seed")) if all((f, s) in both for f in FOLDS))

    def five_fold(runs: pd.DataFrame) -> pd.DataFrame:
        return pd.DataFrame({m: [runs.loc[[(f, s) for f in FOLDS], m].mean(skipna=False) for s in seeds]
                             for m in METRICS})

    if seeds:
        scopes.append(("AVG", five_fold(t), five_fold(c)))
    records = []
    for scope, a, b in scopes:
        record: dict[str, Any] = head | {"scope": scope, "n_pairs": len(a)}
        for m in METRICS:
            x, y = a[m].to_numpy(float), b[m].to_numpy(float)
            if np.isnan(x).any() or np.isnan(y).any():
                x, y = np.array([]), np.array([])
            mean, lo, hi, p = paired_interval(x - y)
            # none in per cent where a control is 0 (a Col-I of 0 %: the points say it)
            rel, rlo, rhi, _ = paired_interval(100.0 * (x - y) / y) if (y != 0).all() else (math.nan,) * 4
            record |= {f"d_{m}": mean, f"d_{m}_lo": lo, f"d_{m}_hi": hi, f"p_{m}": p,
                       f"d_{m}_pct": rel, f"d_{m}_pct_lo": rlo, f"d_{m}_pct_hi": rhi}
        records.append(record)
    return records


def paired_differences(rows: pd.DataFrame) -> pd.DataFrame:
    """Per recipe, variant, comparison and scope the mean differences of :data:`METRICS`, in metres and in per cent
    of the control, with their intervals (NaN where a pair lacks the figure)."""
    records = []
    for (recipe, variant), group in rows.groupby(["recipe", "variant"], sort=True):
        for name, (t_fusion, t_scorer, *added), (c_fusion, c_scorer) in COMPARISONS:
            treated = group
            if added:  # the treatment is the variant with one more tag
                tags = [] if variant == "base" else variant.split(" + ")
                treated = rows[(rows["recipe"] == recipe) & (rows["variant"] == " + ".join(tags + added))]
            records += _scoped_records(_variant(treated, t_fusion, t_scorer), _variant(group, c_fusion, c_scorer),
                                       {"recipe": recipe, "variant": variant, "comparison": name})
    return pd.DataFrame(records)


def mechanism_differences(rows: pd.DataFrame) -> pd.DataFrame:
    """The ablation: each variant against the one with a tag fewer; ``variant`` is the control's."""
    records = []
    for (recipe, fusion, scorer), group in rows.groupby(["recipe", "fusion", "scorer"], sort=True):
        variants = {v: ([] if v == "base" else v.split(" + ")) for v in set(group["variant"])}
        part = group.set_index(["fold", "seed"])
        for treat, t_tags in sorted(variants.items()):
            for ctrl, c_tags in sorted(variants.items()):
                extra = [tag for tag in t_tags if tag not in c_tags]
                if len(t_tags) != len(c_tags) + 1 or len(extra) != 1 or not set(c_tags) <= set(t_tags):
                    continue
                records += _scoped_records(part[part["variant"] == treat], part[part["variant"] == ctrl],
                                           {"recipe": recipe, "variant": ctrl, "comparison": f"+ {extra[0]}",
                                            "fusion": fusion, "scorer": scorer})
    return pd.DataFrame(records)


def _ci(r: pd.Series, key: str, fmt: str, scale: float = 1.0) -> str:
    mean, lo, hi = (scale * r[k] for k in (key, f"{key}_lo", f"{key}_hi"))
    return f"{mean:{fmt}}" if lo != lo else f"{mean:{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"


def _optional(r: pd.Series, metric: str, fmt: str = "+.1f") -> str:
    return "-" if r[f"d_{metric}"] != r[f"d_{metric}"] else _ci(r, f"d_{metric}_pct", fmt)


def _points(r: pd.Series, metric: str) -> str:
    """A share's (Col-I's) difference in percentage points."""
    return "-" if r[f"d_{metric}"] != r[f"d_{metric}"] else _ci(r, f"d_{metric}", "+.1f", scale=100.0)


def differences_markdown(diffs: pd.DataFrame) -> str:
    if diffs.empty:
        return "### Attention study: paired differences\n\n(no comparison has both variants yet)\n"
    lines = ["### Attention study: paired differences (treatment - control, same fold and seed)", "",
             "Mean over pairs with a 95 % paired t interval; negative = the treatment predicts better. "
             f"The paper reports {PAPER_CHANGE_PCT['ade']} % ADE / {PAPER_CHANGE_PCT['fde']} % FDE for "
             "attention over Social-LSTM (five-fold average). `AVG`: the five-fold average per seed.", ""]
    header = ["comparison", "scope", "pairs", "ΔADE %", "ΔFDE %", "ΔADE m", "ΔFDE m", "p (ADE)",
              "ΔADE interacting %", "Δval ADE %"]
    for (recipe, variant), part in diffs.groupby(["recipe", "variant"], sort=True):
        lines += [f"#### recipe `{recipe}`" + ("" if variant == "base" else f", {variant}"), ""]
        lines += table_lines(header, ([r["comparison"], r["scope"], str(r["n_pairs"]), _ci(r, "d_ade_pct", "+.1f"),
                                       _ci(r, "d_fde_pct", "+.1f"), _ci(r, "d_ade", "+.3f"), _ci(r, "d_fde", "+.3f"),
                                       "-" if r["p_ade"] != r["p_ade"] else format(r["p_ade"], ".3f"),
                                       _optional(r, "ade_interacting"), _optional(r, "val_ade", "+.2f")]
                                      for _, r in part.iterrows()))
        lines.append("")
    return "\n".join(lines)


def mechanisms_markdown(diffs: pd.DataFrame) -> str:
    header = ["recipe", "control variant", "fusion / scorer", "+ mechanism", "scope", "pairs", "ΔADE %", "ΔFDE %",
              "ΔADE m", "ΔADE interacting %", "ΔCol-I (points)", "Δval ADE %", "Δval Col-I (points)"]
    rows = ([r["recipe"], r["variant"], f"{r['fusion']} / {r['scorer']}", r["comparison"], r["scope"],
             str(r["n_pairs"]), _ci(r, "d_ade_pct", "+.1f"), _ci(r, "d_fde_pct", "+.1f"), _ci(r, "d_ade", "+.3f"),
             _optional(r, "ade_interacting"), _points(r, "col_pred"), _optional(r, "val_ade", "+.2f"),
             _points(r, "val_col")] for _, r in diffs.iterrows())
    title = "### Mechanisms, one at a time (a variant - the same variant without that mechanism, same fold and seed)"
    return "\n".join([title, "", *table_lines(header, rows)]) + "\n"


def plot_differences(diffs: pd.DataFrame, path: Path) -> None:
    part = diffs[diffs["scope"] != "all"]
    if part.empty:
        return
    plt = pyplot()
    recipes = sorted(set(zip(part["recipe"], part["variant"])))
    scopes = [s for s in [*FOLDS, "AVG"] if s in set(part["scope"])]
    comparisons = [c[0] for c in COMPARISONS if c[0] in set(part["comparison"])]
    fig, axes = plt.subplots(len(recipes), 2, figsize=(12, 3.6 * len(recipes)), squeeze=False)
    width = 0.8 / max(1, len(comparisons))
    x = np.arange(len(scopes))
    for row, (recipe, variant) in enumerate(recipes):
        for col, m in enumerate(METRICS[:2]):
            ax = axes[row, col]
            for k, name in enumerate(comparisons):
                sel = part[(part["recipe"] == recipe) & (part["variant"] == variant)
                           & (part["comparison"] == name)].set_index("scope").reindex(scopes)
                mean = sel[f"d_{m}_pct"].to_numpy(float)
                err = np.vstack((mean - sel[f"d_{m}_pct_lo"].to_numpy(float), sel[f"d_{m}_pct_hi"].to_numpy(float) - mean))
                ax.errorbar(x + (k - (len(comparisons) - 1) / 2) * width, mean, yerr=np.nan_to_num(err), fmt="o",
                            capsize=3, label=name)
            ax.axhline(0.0, color="black", linewidth=0.8)
            ax.axhline(PAPER_CHANGE_PCT[m], color="grey", linestyle="--", linewidth=0.8, label="paper")
            ax.set_xticks(x, [s.upper() for s in scopes])
            ax.set_ylabel(f"Δ{m.upper()} (% of control)")
            shown = recipe if variant == "base" else f"{recipe} + {variant}"
            ax.set_title(f"recipe {shown}: {m.upper()}, 95 % paired t intervals")
        axes[row, 0].legend(fontsize=7)
    save_figure(fig, path, dpi=120)


def study_sections(records: list[dict[str, Any]], out_dir: Path, csv_path: Path | None,
                   written: dict[str, Path], plots: bool = True) -> list[str]:
    """Write the per-run CSV (default ``out_dir/attention_study.csv``) and the differences; the markdown."""
    rows = study_rows(records)
    csv_path = Path(csv_path) if csv_path else out_dir / "attention_study.csv"
    write_csv(rows, csv_path, written, "study", float_format="%.6f")
    counts = rows.groupby(["recipe", "variant", "fusion", "scorer"]).size().rename("runs").reset_index()
    sections = [f"## Attention study ({len(rows)} runs; per-run rows in `{csv_path.name}`)", "",
                *table_lines(["recipe", "variant", "fusion", "scorer", "runs"],
                             ([r.recipe, r.variant, r.fusion, r.scorer, str(r.runs)] for r in counts.itertuples())),
                ""]
    diffs = paired_differences(rows)
    if not diffs.empty:
        write_csv(diffs, out_dir / "attention_study_differences.csv", written, "study_differences",
                  float_format="%.6f")
        if plots:
            plot_differences(diffs, out_dir / "attention_study_differences.png")
            written["plot_study_differences"] = out_dir / "attention_study_differences.png"
    sections.append(differences_markdown(diffs))
    mechanisms = mechanism_differences(rows)
    if not mechanisms.empty:
        write_csv(mechanisms, out_dir / "mechanism_differences.csv", written, "mechanism_differences",
                  float_format="%.6f")
        sections.append(mechanisms_markdown(mechanisms))
    return sections
