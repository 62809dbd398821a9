# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_jitter15_rough (issue 22, FDE and the BIWI scenes): one
# noise level (1.5 cm, what the BIWI recordings' training parts show) on the observed frames of half the training
# windows, with each track's observed roughness as an input (predictor.track_roughness): one level moves a clean
# track's roughness by a fixed amount (about 0.32 m/s^2), a clearer cue than a range of levels from 0 to 3 cm.
# Paired with social_crowd_tuned_overlay_margin and social_crowd_tuned_overlay_margin_jitter_rough.
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_jitter15_rough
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
  jitter_min_std: 0.015
  jitter_max_std: 0.015
modes:
  k: 0
