# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_meanpool (issue 22: UNIV's braking, linear walkers): the
# shipped recipe (social_crowd_tuned_overlay_margin) with each cell of the social grid the mean of its neighbours'
# values instead of their sum (predictor.pooling=mean), so a crowd denser than training is no larger input; with the
# 0.4 m margin the model brakes harder in UNIV's dense test crowds. Paired with social_crowd_tuned_overlay_margin.
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_meanpool
predictor:
  fusion: crowd
  finetune_scorer: true
  pooling: mean
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
modes:
  k: 0
