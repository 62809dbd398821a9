"""Scoring predictions: metrics, baselines on the same windows, the metrics.json record and the results tables."""
