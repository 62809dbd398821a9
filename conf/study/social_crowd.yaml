# @package _global_
# Attention study cell social_crowd (issue 22): the recipe of social_embed with the scorer's pooled crowd embedding sum_j w_ij h_ij (predictor.fusion=crowd) in place of its weights, stage 1's scorer frozen. Paired with social_embed (the weights) and social_crowd_random (the same, untrained scorer).
defaults:
  - override /recipe: improved
study_cell: social_crowd
predictor:
  fusion: crowd
  finetune_scorer: false
scorer:
  kind: trained
modes:
  k: 0
