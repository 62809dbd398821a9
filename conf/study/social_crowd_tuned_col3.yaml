# @package _global_
# Attention study cell social_crowd_tuned_col3 (issue 22, Col-I): social_crowd_tuned with the collision hinge's weight at 3 (train.collision_weight). Paired with
# social_crowd_tuned (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_col3
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_weight: 3.0
modes:
  k: 0
