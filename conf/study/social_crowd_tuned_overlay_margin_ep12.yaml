# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_ep12 (issue 22, FDE): the shipped recipe
# (social_crowd_tuned_overlay_margin) trained twice as long (12 epochs, the cosine schedule stretched to them): its
# kept epoch was the last or next to last on most folds. Paired with social_crowd_tuned_overlay_margin.
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_ep12
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
  epochs: 12
modes:
  k: 0
