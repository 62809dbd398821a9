# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_batch8 (issue 22, FDE): the shipped recipe
# (social_crowd_tuned_overlay_margin) with half the batch (train.batch_windows=8: twice the optimizer steps per
# epoch, 260-350 on the ETH/UCY folds; the epoch kept was the last on most folds, so the recipe may stop short).
# Paired with the shipped recipe's runs (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_batch8
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
  batch_windows: 8
modes:
  k: 0
