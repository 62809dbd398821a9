# @package _global_
# Attention study cell social_random (issue 22's re-run of the paper's question): control: the same, the scorer's architecture untrained (weights from scorer.seed=0).
# Everything else is the recipe's (conf/recipe/improved.yaml) but the multimodal head: the deterministic figures the
# study compares do not depend on it.
defaults:
  - override /recipe: improved
study_cell: social_random
predictor:
  fusion: embed
scorer:
  kind: random
modes:
  k: 0
