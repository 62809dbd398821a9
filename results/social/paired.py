"""Paired differences of one attention-study cell against another, with the figures the study report leaves out.

    python results/social/paired.py social_crowd_tuned_overlay social_crowd_tuned [--seeds 0,1,2]

For every (fold, seed) that both cells have under results/attention_study/runs/: ADE, FDE, Col-I, the TrajNet++
types' ADE (static, linear, interacting) and the validation ADE and Col-I of the epoch kept (metrics.csv), the
five-fold means per seed of each cell, and the treatment - control differences with their 95 % paired t
intervals over all pairs (:func:`predictor.evaluation.study.paired_interval`, the study report's).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from predictor.evaluation.study import paired_interval

RUNS = Path(__file__).resolve().parents[1] / "attention_study" / "runs"
FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
FIGURES = ("ade", "fde", "col_pred", "static", "linear", "interacting", "val_ade", "val_col")


def figures(run: Path) -> dict[str, float] | None:
    """The run's figures, or None while it has no metrics.json."""
    if not (run / "metrics.json").is_file():
        return None
    record = json.loads((run / "metrics.json").read_text())
    history = list(csv.DictReader(open(run / "metrics.csv")))
    kept = min(history, key=lambda row: float(row["val_ade"]))
    types = record["per_type"]
    return {"ade": record["ade"], "fde": record["fde"], "col_pred": record["col_pred"],
            **{kind: types[kind]["ade"] for kind in ("static", "linear", "interacting")},
            "val_ade": float(kept["val_ade"]), "val_col": float(kept["val_col"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("treatment")
    parser.add_argument("control")
    parser.add_argument("--seeds", default="0,1,2")
    args = parser.parse_args()
    pairs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        for fold in FOLDS:
            t, c = (figures(RUNS / cell / f"{fold}_seed{seed}") for cell in (args.treatment, args.control))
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
    for f in FIGURES:
        t = np.array([p[2][f] for p in pairs])
        c = np.array([p[3][f] for p in pairs])
        if f in ("col_pred", "val_col"):
            mean, lo, hi, _ = paired_interval(100.0 * (t - c))
            print(f"{f}: {mean:+.2f} points [{lo:+.2f}, {hi:+.2f}]")
        else:
            mean, lo, hi, _ = paired_interval(100.0 * (t - c) / c)
            print(f"{f}: {mean:+.2f} % [{lo:+.2f}, {hi:+.2f}]")


if __name__ == "__main__":
    main()
