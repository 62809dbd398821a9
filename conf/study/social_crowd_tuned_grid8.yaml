# @package _global_
# Attention study cell social_crowd_tuned_grid8 (issue 22): social_crowd_tuned with a social grid of 8 m (2 m cells)
# instead of 4 m (on the simulated ORCA crowds it took the fine-tuned crowd model's gain over alone from 14 to 17 %).
# Paired with social_crowd_tuned (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_grid8
predictor:
  fusion: crowd
  finetune_scorer: true
  neighborhood_size: 8.0
scorer:
  kind: trained
modes:
  k: 0
