# @package _global_
# Stage 2 as the paper trains it: 30 epochs of RMSprop at lr 0.003.
train:
  epochs: 30
