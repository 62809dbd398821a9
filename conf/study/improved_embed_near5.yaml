# @package _global_
# Follow-up cell improved_embed_near5: improved_embed with the trained scorer limited to each target's 5 nearest
# neighbours (scorer.nearest_k=5): stage 1 trains the scorer on crowds of five humans, ETH/UCY frames hold up to
# fifty, so this asks whether the scorer helps where its inputs look like its training (and it costs 3-4x less).
defaults:
  - override /recipe: improved
study_cell: improved_embed_near5
predictor:
  still_rule: stay   # standing pedestrians predicted still: the study ran before the recipe's cv rule (issue 22)
  social_motion: false  # the study ran before the neighbours' motion in the social tensor (issue 22)
  fusion: embed
scorer:
  kind: trained
  nearest_k: 5
modes:
  k: 0      # no multimodal head: the study ran before the improved recipe had one (issue 23)
train:
  collision_weight: 0.0  # nor the collision hinge (issue 22)
