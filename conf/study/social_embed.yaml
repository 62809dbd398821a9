# @package _global_
# Attention study cell social_embed (issue 22's re-run of the paper's question): the improved recipe of issue 22 (neighbours' motion + collision hinge), stage 1's default scorer.
# Everything else is the recipe's (conf/recipe/improved.yaml) but the multimodal head: the deterministic figures the
# study compares do not depend on it.
defaults:
  - override /recipe: improved
study_cell: social_embed
predictor:
  fusion: embed
scorer:
  kind: trained
modes:
  k: 0
