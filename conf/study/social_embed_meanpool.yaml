# @package _global_
# Attention study cell social_embed_meanpool (issue 22): social_embed with each cell of the social grid the mean of its
# neighbours' values instead of their sum (predictor.pooling=mean): UNIV's crowds are denser than any scene the UNIV
# fold trains on, and a summed cell grows with the crowd. Paired with social_embed.
defaults:
  - override /recipe: improved
study_cell: social_embed_meanpool
predictor:
  fusion: embed
  pooling: mean
scorer:
  kind: trained
modes:
  k: 0
