# @package _global_
# Attention study cell social_none_overlay_margin (issue 22, part 4 with the shipped recipe): the shipped models'
# training (0.4 m margin, crowd overlay) without attention (predictor.fusion=none: the social tensor only).
# Paired with social_crowd_tuned_overlay_margin ("crowd finetuned - none").
defaults:
  - override /recipe: improved
study_cell: social_none_overlay_margin
predictor:
  fusion: none
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
modes:
  k: 0
