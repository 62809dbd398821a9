# @package _global_
# Attention study cell social_embed_nce (issue 22): social_embed plus the Social-NCE term (predictor.model.contrast,
# weight 0.1: chosen on ZARA1's validation split against 1.0, results/social/README.md). Paired with social_embed.
defaults:
  - override /recipe: improved
study_cell: social_embed_nce
predictor:
  fusion: embed
  contrast_dim: 8
scorer:
  kind: trained
modes:
  k: 0
train:
  contrast_weight: 0.1
