# @package _global_
# Attention study cell social_real_crowds (issue 24, part 5): social_embed with the scorer stage 1 trained among
# recorded pedestrians (python -m pipelines.stage1_rl experiment=real_crowds; results/stage1/real_crowds_seed0)
# for the circle-crossing one. Its controls are social_random (the same architecture untrained) and social_none.
defaults:
  - override /recipe: improved
study_cell: social_real_crowds
predictor:
  fusion: embed
scorer:
  kind: trained
  path: ${hydra:runtime.cwd}/attention_rl/assets/scorer_real_crowds.pt
modes:
  k: 0
