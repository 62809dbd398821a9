# @package _global_
# Attention study cell social_none (issue 22's re-run of the paper's question): the same Social-LSTM without attention: what attention is compared with.
# Everything else is the recipe's (conf/recipe/improved.yaml) but the multimodal head: the deterministic figures the
# study compares do not depend on it.
defaults:
  - override /recipe: improved
study_cell: social_none
predictor:
  fusion: none
scorer:
  kind: trained
modes:
  k: 0
