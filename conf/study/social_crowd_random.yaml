# @package _global_
# Attention study cell social_crowd_random (issue 22): the recipe of social_embed with control of social_crowd: the crowd embedding of the scorer's architecture untrained (weights from scorer.seed=0), frozen.
defaults:
  - override /recipe: improved
study_cell: social_crowd_random
predictor:
  fusion: crowd
  finetune_scorer: false
scorer:
  kind: random
modes:
  k: 0
