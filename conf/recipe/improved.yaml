# @package _global_
# The shipped stage 2 recipe: the paper's network, but each pedestrian in its own frame (equivariant to rotating,
# reflecting and shifting the scene), the mean a residual on constant velocity (untrained = CV; standing
# pedestrians continue their last step), trained on its own free-running 12-step rollout (mean Euclidean error +
# a small NLL for sigma/rho + a collision hinge on its own predictions), AdamW with a cosine schedule. The LSTM
# input carries each neighbour's exact offset and relative step and the scorer's crowd embedding; the scorer
# starts from stage 1's RL weights and is fine-tuned with the rest.
#
# How its settings are chosen (the rule for every change to this file): validation figures only, never a test
# scene. A setting is compared with the recipe without it over the five folds, paired by (fold, seed): first
# the validation ADE of the kept epoch, then validation Col-I. It is kept only if its paired difference's 95 %
# interval lies below zero (ADE, or ADE tied and Col-I); where validation ties, the setting with fewer mechanisms
# wins. results/README.md ("How the shipped recipe is chosen") lists each comparison, and the mechanisms that
# lost by this rule, with the commit where their code last lived.
recipe_name: improved
predictor:
  fusion: crowd             # the scorer's crowd embedding sum_j w_ij h_ij (predictor.fusion=none: the control)
  finetune_scorer: true     # validation ADE 0.418-0.419 against 0.424-0.426 with the frozen scorer (three seeds)
  frame: local
  cv_residual: true
  reflect_average: true     # the scene and its mirror image averaged: exact reflection equivariance
  still_speed: 0.05         # m/s: observed speeds all below it = standing, their last observed step continued
  social_motion: true       # each neighbour's exact offset and relative step in the social tensor
  denoise_last: 5           # at prediction (not in training): in a scene whose observed second differences
  #                           anti-correlate (hand-clicked tracks: BIWI's ETH and HOTEL), each walker's last 5
  #                           observed positions on their least-squares line (predictor/model/denoise.py)
modes:
  k: 20                     # a 20-hypothesis head fitted on the trained encoder (predictor/model/modes.py), the 20
  #                           samples of best-of-20 and predict's n_samples; the mean rollout is unchanged
  scale: true               # residuals scaled per walker from its observed speed: a standing walker's 20 collapse
  kde_weight: 1.0           # + the KDE-NLL of the truth under the 20 (clipped as the metric): samples, not a cover
scorer:
  nearest_k: 5              # attend to each target's 5 nearest neighbours (stage 1 trains the scorer on crowds of
  #                           five): as accurate as every neighbour at 2.5x less cost
train:
  optimizer: adamw
  lr: 0.001
  weight_decay: 0.0001
  schedule: cosine
  min_lr_ratio: 0.01
  warmup_steps: 50
  loss: rollout
  nll_weight: 0.01
  collision_weight: 1.0     # the collision hinge on the rollout's own predictions (predictor.training.collision; 1 chosen
  #                           on ZARA1's and HOTEL's validation split: under 1 % of val ADE for a quarter less val Col-I)
  collision_distance: 0.2   # m between predicted centres: Col-I's 2 x 0.1 m
  augment: reflect          # one copy trained on randomly mirrored scenes (half the cost of the mirror average)
  epochs: 6
  batch_windows: 16
