#!/usr/bin/env bash
# Commit the attention study's finished runs (those with a metrics.json) and the report made from them.
# Only each run's small files go in (metrics.json, metrics.csv, data_report.json, .hydra/{config,overrides}.yaml);
# checkpoints stay local. Run it while sweep.sh runs, e.g. every 10 minutes:
#   while sleep 600; do bash results/attention_study/commit_landed.sh; done
set -uo pipefail
cd "$(dirname "$0")/../.."
py="${PYTHON:-.venv/bin/python}"
added=0
for m in results/attention_study/runs/*/*/metrics.json; do
  [ -f "$m" ] || continue
  if ! git ls-files --error-unmatch "$m" >/dev/null 2>&1; then
    d=$(dirname "$m")
    git add -f "$m" "$d/metrics.csv" "$d/data_report.json" "$d/.hydra/config.yaml" "$d/.hydra/overrides.yaml" 2>/dev/null
    added=$((added + 1))
  fi
done
[ "$added" -gt 0 ] || [ "${FORCE:-0}" = 1 ] || exit 0
# issue 22's mechanism runs made outside the study (results/social/sweep_nce.sh, sweep_grid8.sh) are paired with
# its social_embed controls in the same report
OMP_NUM_THREADS=1 "$py" -m pipelines.report results/attention_study/runs --with results/social/runs/nce \
  --with results/social/runs/grid8 --out results/attention_study/report --study-csv results/attention_study.csv > /dev/null && git add results/attention_study/report results/attention_study.csv
n=$(git ls-files 'results/attention_study/runs/*/*/metrics.json' | wc -l)
git commit -q -m "Attention study: $added more run(s) landed ($n in all), report regenerated" \
  -- results/attention_study/runs results/attention_study/report results/attention_study.csv && echo "committed $added ($n in all)"
