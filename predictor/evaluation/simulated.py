"""The simulated benchmark (issue 22): does the social pathway carry anything where neighbours decide the path?

``pipelines.report`` calls this for a sweep holding runs on simulated crowds (``data=sim_orca``,
``data=sim_social_force``, or any ``data=synthetic``). One row per run (:data:`SIM_COLUMNS`, the CSV the README
quotes) and, per dataset and model, the gain of predicting with the neighbours over the same model run on each
pedestrian alone (``ade_alone``: one window per pedestrian), over seeds: the floor asks ``fusion=embed`` to be
at least 15 % better than alone on each dataset.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from predictor.evaluation.study import scorer_label, variant_label

SIM_COLUMNS = ["dataset", "recipe", "fusion", "scorer", "seed", "ade", "fde", "ade_alone", "fde_alone", "col_pred",
               "cv_ade", "cv_fde", "variant", "run"]
_KEYS = ["dataset", "recipe", "variant", "fusion", "scorer"]


def simulated_dataset(record: dict[str, Any]) -> str | None:
    """``orca`` or ``social_force`` (the solver of a synthetic run's crowds), None for a run on recorded people."""
    if record.get("data") != "synthetic":
        return None
    synthetic = ((record.get("config") or {}).get("data") or {}).get("synthetic") or {}
    return str(synthetic.get("solver") or "orca")  # runs recorded before the solver key were ORCA's


def simulated_rows(records: list[tuple[Path, dict[str, Any]]]) -> pd.DataFrame:
    """One row per Social-LSTM run on simulated crowds, :data:`SIM_COLUMNS`, sorted by dataset, model, seed."""
    rows = []
    for path, r in records:
        dataset = simulated_dataset(r)
        if dataset is None or r.get("model") != "social_lstm":
            continue
        cv = (r.get("baselines") or {}).get("constant_velocity") or {}
        rows.append({"dataset": dataset, "recipe": r.get("recipe") or "paper", "fusion": r.get("fusion") or "none",
                     "scorer": scorer_label(r), "seed": int(r["seed"]),
                     **{k: r.get(k) for k in ("ade", "fde", "ade_alone", "fde_alone", "col_pred")},
                     "cv_ade": cv.get("ade"), "cv_fde": cv.get("fde"), "variant": variant_label(r),
                     "run": path.parent.name})
    table = pd.DataFrame(rows, columns=SIM_COLUMNS)
    return table.sort_values(_KEYS + ["seed"]).reset_index(drop=True) if not table.empty else table


def gains(rows: pd.DataFrame) -> pd.DataFrame:
    """Per dataset and model: seeds, mean ADE / FDE, ADE alone, CV's ADE, and the gain over alone
    (1 - ade / ade_alone, per cent) as its mean and its smallest value over the seeds."""
    frame = rows.assign(gain_pct=100.0 * (1.0 - rows["ade"] / rows["ade_alone"]))
    out = frame.groupby(_KEYS).agg(seeds=("seed", "nunique"), ade=("ade", "mean"), fde=("fde", "mean"),
                                   ade_alone=("ade_alone", "mean"), cv_ade=("cv_ade", "mean"),
                                   col_pred=("col_pred", "mean"), gain_pct=("gain_pct", "mean"),
                                   min_gain_pct=("gain_pct", "min"))
    return out.reset_index()


def simulated_sections(records: list[tuple[Path, dict[str, Any]]], out_dir: Path, csv_path: Path | None,
                       written: dict[str, Path]) -> list[str]:
    """Write the per-run CSV (default ``out_dir/simulated_benchmark.csv``) and the gains table; the markdown."""
    rows = simulated_rows(records)
    if rows.empty:
        return []
    csv_path = Path(csv_path) if csv_path else out_dir / "simulated_benchmark.csv"
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    rows.to_csv(csv_path, index=False, float_format="%.6f")
    written["simulated"] = csv_path
    table = gains(rows)
    table.to_csv(out_dir / "simulated_gains.csv", index=False, float_format="%.6f")
    written["simulated_gains"] = out_dir / "simulated_gains.csv"
    lines = [f"## Simulated benchmark ({len(rows)} runs; per-run rows in `{csv_path.name}`)", "",
             "Gain = 1 - ADE / ADE alone (the same model, each pedestrian predicted without its neighbours).", "",
             "| dataset | recipe | variant | fusion | scorer | seeds | ADE | FDE | ADE alone | CV ADE | Col-I "
             "| gain (mean, min over seeds) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r.dataset} | {r.recipe} | {r.variant} | {r.fusion} | {r.scorer} | {r.seeds} | {r.ade:.3f} "
              f"| {r.fde:.3f} | {r.ade_alone:.3f} | {r.cv_ade:.3f} | {100 * r.col_pred:.1f} % "
              f"| {r.gain_pct:+.1f} %, {r.min_gain_pct:+.1f} % |" for r in table.itertuples()]
    return lines + [""]
