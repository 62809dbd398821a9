"""Paired differences of one attention-study cell against another, with the figures the study report leaves out.

    python results/social/paired.py social_crowd_tuned_overlay social_crowd_tuned [--seeds 0,1,2]
    python results/social/paired.py 'eth_clock/runs/{fold}_seed{seed}' social_crowd_tuned --by-fold
    python results/social/paired.py 'social/runs/motion/{fold}_w1.0_seed{seed}' \
        'social/runs/collision/{fold}_w0.0_seed{seed}' --seeds 0

For every (fold, seed) that both cells have in the runs tables results/*/runs.jsonl (a cell is an attention-study
cell, whose rows are ``attention_study/runs/<cell>/<fold>_seed<seed>``, or a pattern of run names with ``{fold}``
and ``{seed}``): ADE, FDE, Col-I, the TrajNet++ types' ADE (static, linear,
interacting) and the validation ADE and Col-I of the epoch kept, the five-fold means per seed of each cell, and the
treatment - control differences with their 95 % paired t intervals over all pairs
(:func:`predictor.evaluation.study.paired_interval`, the study report's).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from predictor.evaluation.report import read_table
from predictor.evaluation.study import paired_interval

RESULTS = Path(__file__).resolve().parents[1]
FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
FIGURES = ("ade", "fde", "col_pred", "static", "linear", "interacting", "val_ade", "val_col")


def figures(row: dict) -> dict[str, float]:
    """A run's figures (its row of the study table; NaN where it lacks one, e.g. per_type in the earliest cells)."""
    types = row.get("per_type") or {}
    figure = {"ade": row.get("ade"), "fde": row.get("fde"), "col_pred": row.get("col_pred"),
              **{kind: (types.get(kind) or {}).get("ade") for kind in ("static", "linear", "interacting")},
              "val_ade": row.get("val_ade"), "val_col": row.get("val_col")}
    return {key: float("nan") if value is None else float(value) for key, value in figure.items()}


def run_name(cell: str, fold: str, seed: int) -> str:
    """A cell's run of one fold and seed: a study cell's folder, or the pattern filled in."""
    return cell.format(fold=fold, seed=seed) if "{" in cell else f"attention_study/runs/{cell}/{fold}_seed{seed}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("treatment")
    parser.add_argument("control")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--by-fold", action="store_true", help="also each fold's difference, paired over seeds")
    args = parser.parse_args()
    runs = {row["run"]: figures(row) for table in sorted(RESULTS.glob("*/runs.jsonl")) for row in read_table(table)
            if row.get("model") == "social_lstm"}
    pairs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        for fold in FOLDS:
            t, c = (runs.get(run_name(cell, fold, seed)) for cell in (args.treatment, args.control))
            if t is not None and c is not None:
                pairs.append((fold, seed, t, c))
    print(f"{args.treatment} - {args.control}: {len(pairs)} pairs")
    for seed in sorted({s for _, s, _, _ in pairs}):
        rows = [(t, c) for _, s, t, c in pairs if s == seed]
        if len(rows) == len(FOLDS):
            for name, k in (("treatment", 0), ("control", 1)):
                means = {f: np.mean([r[k][f] for r in rows]) for f in FIGURES}
                print(f"seed {seed} five-fold {name}: " + ", ".join(
                    f"{f} {100 * v:.2f} %" if f.endswith("col") or f == "col_pred" else f"{f} {v:.4f}"
                    for f, v in means.items()))
    groups = [("all pairs", pairs)]
    if args.by_fold:
        groups += [(fold, [p for p in pairs if p[0] == fold]) for fold in FOLDS if any(p[0] == fold for p in pairs)]
    for label, group in groups:
        print(f"{label} ({len(group)} pairs):")
        for f in FIGURES:
            t = np.array([p[2][f] for p in group])
            c = np.array([p[3][f] for p in group])
            if f in ("col_pred", "val_col"):
                mean, lo, hi, _ = paired_interval(100.0 * (t - c))
                print(f"  {f}: {mean:+.2f} points [{lo:+.2f}, {hi:+.2f}]")
            else:
                mean, lo, hi, _ = paired_interval(100.0 * (t - c) / c)
                print(f"  {f}: {mean:+.2f} % [{lo:+.2f}, {hi:+.2f}]  ({np.mean(t):.4f} against {np.mean(c):.4f})")


if __name__ == "__main__":
    main()
