# Baseline: the last observed displacement, repeated for the 12 predicted steps.
name: constant_velocity
fusion: null
