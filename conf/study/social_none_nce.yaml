# @package _global_
# Attention study cell social_none_nce (issue 22): social_none plus the Social-NCE term (as social_embed_nce), the
# control of social_embed_nce for the paper's question. Paired with social_none and social_embed_nce.
defaults:
  - override /recipe: improved
study_cell: social_none_nce
predictor:
  fusion: none
  contrast_dim: 8
scorer:
  kind: trained
modes:
  k: 0
train:
  contrast_weight: 0.1
