# ORCA crowds like ETH/UCY's (crowdenv.crowds): 5-30 humans crossing a 14 m square, each at a speed drawn from
# 8 s windows of the training-only recordings (the slow windows stand still: about 14 % of the humans), half of
# the walkers in groups of 2-3 walking side by side to a shared goal.
defaults:
  - base
  - _self_

scenario: square_crossing
square_width: 14.0
human_num: [5, 30]
max_humans: 30
crowd:
  speeds: recorded
  recordings: [uni_examples, crowds_zara03]
  standing_speed: 0.15
  standing_share: null  # null: the recordings' share of standing windows
  group_share: 0.5
  group_size: [2, 3]
  group_spacing: 0.75
  data_root: null
