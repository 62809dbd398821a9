#!/usr/bin/env bash
# The shipped models on ETH's true clock: each on its own fold with data.eth_version=original (the ETH fold's test
# scene is BIWI's annotation; the other folds' test scenes are the same files as with Social GAN's, so their rows
# repeat the shipped figures), all_scenes on the val parts. From the checkout root:
#
#   bash results/eth_clock/evaluate_shipped.sh && \
#     python -m pipelines.report results/stage2/runs/ship_original --to-table results/stage2/runs.jsonl
set -euo pipefail
cd "$(dirname "$0")/../.."
py="${PYTHON:-.venv/bin/python}"
for name in eth_crowd eth_none hotel_crowd hotel_none univ_crowd univ_none zara1_crowd zara1_none zara2_crowd \
            zara2_none all_scenes; do
  fold="${name%_*}"; [ "$name" = all_scenes ] && fold=all
  out="results/stage2/runs/ship_original/$name"
  [ -f "$out/metrics.json" ] && { echo "done $out"; continue; }
  OMP_NUM_THREADS=1 "$py" -m pipelines.evaluate "checkpoint=predictor/assets/$name.pt" data=eth_ucy \
    "data.fold=$fold" data.eth_version=original "hydra.run.dir=$out" > /dev/null && echo "done $out"
done
