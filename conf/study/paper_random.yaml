# @package _global_
# Attention study extra cell paper_random: the paper recipe's control, the scorer's architecture untrained
# (weights from scorer.seed=0). Asks whether paper_embed's seed-0 gain (-6 % against paper_none, the paper's
# figure) needs the RL scorer at all.
defaults:
  - override /recipe: paper
study_cell: paper_random
predictor:
  fusion: embed
scorer:
  kind: random
