# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_ema (issue 22, FDE): the shipped recipe
# (social_crowd_tuned_overlay_margin) with validation and best.pt on an exponential moving average of the weights,
# decay 0.995 per optimizer step (an average over the last ~200 steps, about an epoch: 130-175 steps per epoch on the
# ETH/UCY folds). Paired with the shipped recipe's runs (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_ema
predictor:
  fusion: crowd
  finetune_scorer: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
  ema_decay: 0.995
modes:
  k: 0
