# @package _global_
# Attention study cell social_embed_grid8 (issue 22): social_embed with a social grid of 8 m (2 m cells) instead of
# 4 m (on the simulated ORCA crowds it took the gain over alone from 13 to 16 %). Paired with social_embed.
defaults:
  - override /recipe: improved
study_cell: social_embed_grid8
predictor:
  fusion: embed
  neighborhood_size: 8.0
scorer:
  kind: trained
modes:
  k: 0
