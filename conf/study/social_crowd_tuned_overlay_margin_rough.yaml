# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_rough (issue 22): the shipped recipe
# (social_crowd_tuned_overlay_margin) with each track's observed roughness as an input (predictor.track_roughness)
# and no added noise: what the input does alone. Paired with social_crowd_tuned_overlay_margin; the cell with both
# is social_crowd_tuned_overlay_margin_jitter_rough.
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_rough
predictor:
  fusion: crowd
  finetune_scorer: true
  track_roughness: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
modes:
  k: 0
