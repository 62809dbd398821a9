# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_jitter15 (issue 22, the BIWI scenes): the shipped recipe
# (social_crowd_tuned_overlay_margin) with annotation noise of one level, 1.5 cm (what the BIWI recordings'
# training parts show), on the observed frames of half the training windows (predictor/training/jitter.py). The
# first cell (_jitter: 0-3 cm) taught the model to distrust every observed speed; one level can be told from a
# clean track. Paired with social_crowd_tuned_overlay_margin and social_crowd_tuned_overlay_margin_jitter.
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_jitter15
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
  jitter_augment: 0.5
  jitter_min_std: 0.015
  jitter_max_std: 0.015
modes:
  k: 0
