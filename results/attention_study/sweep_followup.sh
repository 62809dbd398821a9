#!/usr/bin/env bash
# The attention study's follow-up cell (results/README.md): improved_embed with the trained scorer limited to
# each target's 5 nearest neighbours (conf/study/improved_embed_near5.yaml), seeds 0-2, five folds. Run it from a
# git worktree of the commit that added scorer.nearest_k (or any later one that computes the same):
#
#   git worktree add --detach ../study-near <commit> && bash results/attention_study/sweep_followup.sh ../study-near
#
# Same rules as sweep.sh: runs land in THIS checkout's results/attention_study/runs/, a finished run is skipped,
# an unfinished one resumes; JOBS parallel jobs (default 2), one torch thread each.
set -euo pipefail
exec bash "$(dirname "$0")/sweep_cell.sh" "${1:?usage: sweep_followup.sh <worktree of the follow-up commit>}" \
  improved_embed_near5 0,1,2
