# @package _global_
# Attention study cell social_embed_scale (issue 22): social_embed with each training window scaled by a factor drawn
# log-uniformly from [1/1.5, 1.5] (train.scale_augment): a model that has seen walkers of every pace. Paired with
# social_embed (same folds, same seeds, every other random stream unchanged).
defaults:
  - override /recipe: improved
study_cell: social_embed_scale
predictor:
  fusion: embed
scorer:
  kind: trained
modes:
  k: 0
train:
  scale_augment: 1.5
