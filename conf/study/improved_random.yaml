# @package _global_
# Attention study cell improved_random: control: the scorer's architecture untrained (weights from scorer.seed=0).
defaults:
  - override /recipe: improved
study_cell: improved_random
predictor:
  fusion: embed
scorer:
  kind: random
  nearest_k: null   # every neighbour: the study ran before the improved recipe's default became 5
modes:
  k: 0      # no multimodal head: the study ran before the improved recipe had one (issue 23)
