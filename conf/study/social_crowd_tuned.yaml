# @package _global_
# Attention study cell social_crowd_tuned (issue 22): the recipe of social_embed with social_crowd with the scorer fine-tuned end to end from stage 1's weights (predictor.finetune_scorer=true). Paired with social_crowd (frozen) and social_crowd_random_tuned (does the RL start carry anything?).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
modes:
  k: 0
