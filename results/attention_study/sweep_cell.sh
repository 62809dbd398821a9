#!/usr/bin/env bash
# One more attention-study cell (results/README.md, "Extra cells"), five folds, the given seeds:
#
#   git worktree add --detach ../study-extra <commit> && bash results/attention_study/sweep_cell.sh ../study-extra paper_random 0
#
# Same rules as sweep.sh: runs land in THIS checkout's results/attention_study/runs/<cell>/, a finished run is
# skipped, an unfinished one resumes from its checkpoint; JOBS parallel jobs (default 2), one torch thread each.
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
study="$(cd "${1:?usage: sweep_cell.sh <worktree> <cell> <seeds, e.g. 0,1,2>}" && pwd)"
cell="${2:?usage: sweep_cell.sh <worktree> <cell> <seeds>}"
seeds="${3:?usage: sweep_cell.sh <worktree> <cell> <seeds>}"
py="${PYTHON:-$here/.venv/bin/python}"
out="$here/results/attention_study/runs"
cd "$study"
export PYTHONPATH="$study"
"$py" -m pipelines.stage2_predict -m "seed=$seeds" "study=$cell" data.fold=eth,hotel,univ,zara1,zara2 \
  train.num_threads=1 train.progress_bar=false eval.plots=false resume=true hydra.launcher.n_jobs="${JOBS:-2}" \
  "hydra.sweep.dir=$out" 'hydra.sweep.subdir=${study_cell}/${data.fold}_seed${seed}'
