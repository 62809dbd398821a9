#!/usr/bin/env bash
# Issue 22, part 5: the shipped models of the recipe issue 22 left (`improved`: the neighbours' offset and relative
# step in the social tensor, the collision hinge on the model's own rollout, attention on each target's 5 nearest)
# with issue 23's 20-hypothesis head. Usage, from this checkout:
#
#   git worktree add --detach ../ship <commit> && bash results/stage2/ship_social.sh ../ship
#
# 1. The five folds: a head (modes.k=20, kde, scaled per walker: the recipe's) fitted on the frozen encoder of the
#    attention study's seed-1 runs of social_embed and social_none (results/attention_study/runs/social_*/
#    <fold>_seed1/checkpoints/best.pt: the deterministic figures are those runs', unchanged by the head). Seed 1
#    because its checkpoints were kept; seed 0's were made on a machine that is gone (its figures are within 0.002 m
#    of seed 1's on every fold mean, results/attention_study/report/).
# 2. The all-scene model (data.fold=all: trained on the train parts of all eight recordings, its epoch and head
#    chosen and it is scored on their val parts), trained from scratch, seed 0.
# 3. Each exported to predictor/assets/ (pipelines.export_model: the best checkpoint without optimizer state).
#
# Runs land in THIS checkout's results/stage2/runs/<fold>_<fusion>_social/; a finished run is skipped.
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(cd "${1:?usage: ship_social.sh <worktree>}" && pwd)"
py="${PYTHON:-$here/.venv/bin/python}"
out="$here/results/stage2/runs"
study="$here/results/attention_study/runs"
cd "$work"
export PYTHONPATH="$work" OMP_NUM_THREADS=1
common=(train.num_threads=1 train.progress_bar=false eval.plots=false resume=true)
"$py" -m pipelines.stage2_predict -m data.fold=eth,hotel,univ,zara1,zara2 predictor.fusion=embed,none seed=1 \
  "modes.from_checkpoint=$study/social_\${predictor.fusion}/\${data.fold}_seed1/checkpoints/best.pt" \
  "${common[@]}" hydra.launcher.n_jobs="${JOBS:-2}" "hydra.sweep.dir=$out" \
  'hydra.sweep.subdir=${data.fold}_${predictor.fusion}_social'
"$py" -m pipelines.stage2_predict data.fold=all predictor.fusion=embed seed=0 "${common[@]}" \
  "hydra.run.dir=$out/all_embed_social"
for fold in eth hotel univ zara1 zara2; do
  for fusion in embed none; do
    "$py" -m pipelines.export_model "$out/${fold}_${fusion}_social" "${fold}_${fusion}" --out "$here/predictor/assets"
  done
done
"$py" -m pipelines.export_model "$out/all_embed_social" all_scenes --out "$here/predictor/assets"
