# @package _global_
# Attention study cell social_crowd_random_tuned (issue 22): the recipe of social_embed with social_crowd_tuned from random weights (scorer.seed=0) instead of stage 1's: the control of the RL start.
defaults:
  - override /recipe: improved
study_cell: social_crowd_random_tuned
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: random
modes:
  k: 0
