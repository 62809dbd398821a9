# @package _global_
# Attention study cell paper_none: the reproduction's Social-LSTM (paper recipe).
defaults:
  - override /recipe: paper
study_cell: paper_none
predictor:
  fusion: none
scorer:
  kind: trained
