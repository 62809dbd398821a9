# @package _global_
# Attention study cell social_crowd_tuned_overlay (issue 22, denser crowds than training): social_crowd_tuned with
# half the training windows overlaid in pairs into one denser scene (train.overlay_augment, predictor/training/
# overlay.py: the second crowd rotated and moved onto the first, kept only where the true paths stay 0.5 m apart).
# Paired with social_crowd_tuned (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  overlay_augment: 0.5
modes:
  k: 0
