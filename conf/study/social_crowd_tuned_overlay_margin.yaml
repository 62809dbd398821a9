# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin (issue 22, Col-I in dense crowds): social_crowd_tuned_overlay
# with the collision hinge's 0.4 m margin of social_crowd_tuned_margin. Paired with social_crowd_tuned and each of
# the two alone (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
modes:
  k: 0
