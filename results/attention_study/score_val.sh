#!/usr/bin/env bash
# Score a study cell's runs on their fold's VALIDATION split (pipelines.evaluate eval.split=val): the split that
# chose each checkpoint, so a choice between cells (issue 22: the collision hinge's margin and weight) never looks
# at a test scene. Usage, from this checkout: bash results/attention_study/score_val.sh <cell> <seeds, e.g. 1 or 0,1>
# Each run's record lands in results/attention_study/val/<cell>/<fold>_seed<seed>/metrics.json (skipped if there);
# the table: python -m pipelines.report results/attention_study/val --out results/attention_study/val/report
set -euo pipefail
here="$(cd "$(dirname "$0")/../.." && pwd)"
cell="${1:?usage: score_val.sh <cell> <seeds>}"
seeds="${2:?usage: score_val.sh <cell> <seeds>}"
py="${PYTHON:-$here/.venv/bin/python}"
cd "$here"
export OMP_NUM_THREADS=1
for seed in ${seeds//,/ }; do
  for fold in eth hotel univ zara1 zara2; do
    run="results/attention_study/runs/$cell/${fold}_seed$seed"
    out="results/attention_study/val/$cell/${fold}_seed$seed"
    [ -f "$out/metrics.json" ] && continue
    "$py" -m pipelines.evaluate "checkpoint=$run/checkpoints/best.pt" data=eth_ucy "data.fold=$fold" eval.split=val \
      eval.per_type=false "seed=$seed" "hydra.run.dir=$out"
  done
done
