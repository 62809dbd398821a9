# @package _global_
# Attention study cell social_crowd_tuned_fde (issue 22, FDE): social_crowd_tuned with an extra FDE term in the
# rollout loss (train.fde_weight 0.5: the mean Euclidean error of the 12th frame, added to the ADE term). Paired
# with social_crowd_tuned (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_fde
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  fde_weight: 0.5
modes:
  k: 0
