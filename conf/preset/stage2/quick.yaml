# @package _global_
# Minutes on 2 cores: one fold, two epochs, fewer sampled rollouts.
train:
  epochs: 2
  batch_windows: 128
eval:
  trajectory_plots: 2
