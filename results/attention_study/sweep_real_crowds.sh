#!/usr/bin/env bash
# Issue 24, part 5: does a scorer trained among recorded pedestrians help stage 2? The cell social_real_crowds
# (conf/study/social_real_crowds.yaml: issue 22's recipe, fusion=embed, attention_rl/assets/scorer_real_crowds.pt)
# five folds x seeds 0-2; its controls social_random and social_none are sweep_social.sh's runs (same folds, seeds,
# data order). Run it from a git worktree of a commit that ships the scorer; re-run the same command after any kill:
#
#   git worktree add --detach ../realcrowds <commit> && JOBS=1 bash results/attention_study/sweep_real_crowds.sh ../realcrowds
#
# Same rules as sweep.sh: runs land in THIS checkout's results/attention_study/runs/<cell>/<fold>_seed<seed>/, a
# finished run is skipped, an unfinished one resumes from its last checkpoint; JOBS jobs, one torch thread each.
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
study="$(cd "${1:?usage: sweep_real_crowds.sh <worktree of a commit with the scorer>}" && pwd)"
py="${PYTHON:-$here/.venv/bin/python}"
out="$here/results/attention_study/runs"
cd "$study"
export PYTHONPATH="$study" OMP_NUM_THREADS=1
common=(train.num_threads=1 train.progress_bar=false eval.plots=false resume=true hydra.launcher.n_jobs="${JOBS:-1}"
        "hydra.sweep.dir=$out" 'hydra.sweep.subdir=${study_cell}/${data.fold}_seed${seed}')
for seed in ${SEEDS:-0 1 2}; do
  "$py" -m pipelines.stage2_predict -m seed="$seed" study=social_real_crowds data.fold=eth,hotel,univ,zara1,zara2 \
    "${common[@]}"
done
