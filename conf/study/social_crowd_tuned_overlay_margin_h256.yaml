# @package _global_
# Attention study cell social_crowd_tuned_overlay_margin_h256 (issue 22, FDE): the shipped recipe
# (social_crowd_tuned_overlay_margin) with twice the LSTM state (predictor.hidden_dim=256) and twice the position and
# social embeddings (predictor.embedding_dim=128): is the model too small to use what it sees? Paired with the
# shipped recipe's runs (same fold, same seed).
defaults:
  - override /recipe: improved
study_cell: social_crowd_tuned_overlay_margin_h256
predictor:
  fusion: crowd
  finetune_scorer: true
  hidden_dim: 256
  embedding_dim: 128
scorer:
  kind: trained
train:
  collision_margin: 0.4
  overlay_augment: 0.5
modes:
  k: 0
