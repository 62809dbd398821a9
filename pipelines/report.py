"""Turn a sweep directory into the results tables (markdown + CSV) and comparison plots.

Usage: ``python -m pipelines.report DIR [--with DIR2 ...] [--out OUT] [--study-csv CSV] [--simulated-csv CSV]``.
Every ``metrics.json`` below DIR (and below each ``--with`` directory: stage 2 runs kept elsewhere, e.g. a
mechanism's runs beside the attention study's controls) is
one stage 2 run (:mod:`predictor.evaluation.report`; runs of the attention study also get its per-run CSV and
paired differences, :mod:`predictor.evaluation.study`); every ``stage1_metrics.json`` is one stage 1 run
(:mod:`attention_rl.report`); runs on simulated crowds make the simulated benchmark
(:mod:`predictor.evaluation.simulated`). ``results.md`` holds every section that applies.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from attention_rl.report import Stage1ReportError, find_stage1_runs, make_stage1_report
from pipelines.cli import run_command
from predictor.evaluation.report import ReportError, read_records, stage2_sections
from predictor.evaluation.simulated import simulated_sections
from predictor.evaluation.study import study_sections


def make_report(sweep_dir: Path, out_dir: Path | None = None, study_csv: Path | None = None,
                simulated_csv: Path | None = None, also: list[Path] | None = None) -> dict[str, Path]:
    """Write results.md, results_*.csv and comparison plots (and, for runs of the attention study, its
    per-run CSV at ``study_csv`` and the paired differences; for runs on simulated crowds, the simulated
    benchmark's per-run CSV at ``simulated_csv``); returns the written paths."""
    sweep_dir = Path(sweep_dir)
    out_dir = Path(out_dir) if out_dir else sweep_dir / "report"
    for extra in also or []:
        if not Path(extra).is_dir():
            raise ReportError(f"--with {extra}: not a directory")
    sources = [sweep_dir, *map(Path, also or [])]
    has_stage2 = any(any(d.rglob("metrics.json")) for d in sources)
    stage1_paths = find_stage1_runs(sweep_dir)
    if not has_stage2 and not stage1_paths:
        raise ReportError(f"{sweep_dir}: no metrics.json (stage 2) or stage1_metrics.json (stage 1) found "
                          f"below this directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    sections = [f"# Results of {' + '.join(map(str, sources))}", ""]
    if stage1_paths:
        try:
            markdown, stage1_written = make_stage1_report(sweep_dir, out_dir)
        except Stage1ReportError as error:
            raise ReportError(str(error)) from error
        sections.append(markdown)
        written.update(stage1_written)
    if has_stage2:
        sections += stage2_sections(sources, out_dir, written)
        found = read_records(sources)
        records = [record for _, record in found]
        sections += simulated_sections(found, out_dir, simulated_csv, written)
        if any(record.get("study_cell") for record in records):
            try:
                sections += study_sections(records, out_dir, study_csv, written)
            except ValueError as error:
                raise ReportError(f"{sweep_dir}: {error}") from error
    markdown_path = out_dir / "results.md"
    markdown_path.write_text("\n".join(sections))
    written["markdown"] = markdown_path
    return written


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweep_dir", type=Path, help="directory holding the sweep's run directories")
    parser.add_argument("--with", dest="also", type=Path, action="append", default=[],
                        help="another directory whose stage 2 runs are read with DIR's (repeatable)")
    parser.add_argument("--out", type=Path, default=None, help="output directory (default DIR/report)")
    parser.add_argument("--study-csv", type=Path, default=None,
                        help="where the attention study's per-run CSV goes (default OUT/attention_study.csv)")
    parser.add_argument("--simulated-csv", type=Path, default=None,
                        help="where the simulated benchmark's per-run CSV goes (default OUT/simulated_benchmark.csv)")
    args = parser.parse_args(argv)
    written = make_report(args.sweep_dir, args.out, args.study_csv, args.simulated_csv, args.also)
    print(written["markdown"].read_text())
    for name, path in written.items():
        print(f"wrote {name}: {path}")


if __name__ == "__main__":
    run_command(main)
