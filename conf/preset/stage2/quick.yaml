# @package _global_
# Minutes on 2 cores: one fold (ETH), two epochs, two trajectory plots.
train:
  epochs: 2
eval:
  trajectory_plots: 2
modes:
  epochs: 10  # the multimodal head (recipe=improved): a quarter of its full fit
