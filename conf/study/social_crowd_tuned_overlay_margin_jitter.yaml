# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_jitter (issue 22, FDE and the BIWI scenes): the shipped
# recipe (social_crowd_tuned_overlay_margin) with annotation noise on the observed frames of half the training
# windows (train.jitter_augment, predictor/training/jitter.py; up to 3 cm, twice what the BIWI recordings' training
# parts show). Paired with social_crowd_tuned_overlay_margin (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_jitter
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
  jitter_augment: 0.5
modes:
  k: 0
