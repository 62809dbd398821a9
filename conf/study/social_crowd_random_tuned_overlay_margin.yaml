# @package _global_
# Attention study cell social_crowd_random_tuned_overlay_margin (issue 22, part 4 with the shipped recipe): the
# shipped models' cell (social_crowd_tuned_overlay_margin) with the scorer fine-tuned from random weights instead
# of stage 1's RL ones: does the RL start carry anything? Paired with social_crowd_tuned_overlay_margin.
defaults:
  - override /recipe: improved
study_cell: social_crowd_random_tuned_overlay_margin
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: random
train:
  collision_margin: 0.4
  overlay_augment: 0.5
modes:
  k: 0
