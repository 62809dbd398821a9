# @package _global_
# Attention study cell social_crowd_tuned_margin03 (issue 22, Col-I): social_crowd_tuned with the collision hinge's margin
# at 0.3 m (train.collision_margin: clearance out to the smaller of 0.3 m and the pair's true gap). Paired with
# social_crowd_tuned (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_margin03
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.3
modes:
  k: 0
