#!/usr/bin/env bash
# Does ETH on its true clock help the other folds? The shipped recipe (study cell social_crowd_tuned, whose runs
# on Social GAN's ETH files are in results/attention_study/runs.jsonl) on HOTEL, UNIV, ZARA1 and ZARA2 with
# data.eth_version=original (ETH's train and val parts from BIWI's annotation), seeds 0-2:
#
#   git worktree add --detach ../eth-clock <commit> && bash results/eth_clock/sweep.sh ../eth-clock
#
# Runs land in THIS checkout's results/eth_clock/runs/<fold>_seed<seed>/; a finished run is skipped, an unfinished
# one resumes from its checkpoint; JOBS parallel jobs (default 2), one torch thread each.
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
study="$(cd "${1:?usage: sweep.sh <worktree>}" && pwd)"
py="${PYTHON:-$here/.venv/bin/python}"
cd "$study"
export PYTHONPATH="$study"
"$py" -m pipelines.stage2_predict -m "seed=${SEEDS:-0,1,2}" study=social_crowd_tuned data.eth_version=original \
  data.fold="${FOLDS:-hotel,univ,zara1,zara2}" train.num_threads=1 train.progress_bar=false eval.plots=false \
  resume=true hydra.launcher.n_jobs="${JOBS:-2}" "hydra.sweep.dir=$here/results/eth_clock/runs" \
  'hydra.sweep.subdir=${data.fold}_seed${seed}'
