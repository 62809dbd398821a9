# @package _global_
# Stage 2 at full length: the recipe (conf/recipe/) sets the epochs, 30 for `paper`.
