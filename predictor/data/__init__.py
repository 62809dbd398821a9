"""Data in: trajectory files -> validated tables -> fixed-length windows (the evaluation protocol's rule)."""
