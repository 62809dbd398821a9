# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_jitter_rough (issue 22, FDE and the BIWI scenes): the
# jitter cell (social_crowd_tuned_overlay_margin_jitter: annotation noise of 0-3 cm on the observed frames of half
# the training windows) with each track's observed roughness as an input (predictor.track_roughness): a model that
# has seen noisy tracks distrusted every observed speed; one that reads the roughness can tell a jittering track
# from a smooth one. Paired with social_crowd_tuned_overlay_margin and social_crowd_tuned_overlay_margin_jitter.
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_jitter_rough
predictor:
  fusion: crowd
  finetune_scorer: true
  track_roughness: true
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
  jitter_augment: 0.5
modes:
  k: 0
