# @package _global_
# Attention study cell social_crowd_tuned_overlay1_margin (issue 22: UNIV's braking, FDE): the shipped recipe
# (social_crowd_tuned_overlay_margin) with the crowd overlay on every pair of training windows that its clearance
# lets through (p = 1 instead of 0.5): more dense scenes where people keep walking. Paired with
# social_crowd_tuned_overlay_margin (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay1_margin
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 1.0
modes:
  k: 0
