# Baseline: least-squares line through the 8 observed points, extrapolated.
name: linear
fusion: null
