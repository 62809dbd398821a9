# @package _global_
# Attention study cell improved_embed: the paper's model (attention embedded in the LSTM input), stage 1's default scorer.
defaults:
  - override /recipe: improved
study_cell: improved_embed
predictor:
  still_rule: stay   # standing pedestrians predicted still: the study ran before the recipe's cv rule (issue 22)
  social_motion: false  # the study ran before the neighbours' motion in the social tensor (issue 22)
  fusion: embed
scorer:
  kind: trained
  nearest_k: null   # every neighbour: the study ran before the improved recipe's default became 5
modes:
  k: 0      # no multimodal head: the study ran before the improved recipe had one (issue 23)
train:
  collision_weight: 0.0  # nor the collision hinge (issue 22)
