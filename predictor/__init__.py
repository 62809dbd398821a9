"""Stage 2: the (Attention-)Social-LSTM that predicts where pedestrians walk, grouped by job.

* :mod:`predictor.data` — data in: ETH/UCY files and the window rule (``eth_ucy``), your own recordings
  (``own_files``), TrajNet++ ndjson in and out (``ndjson``), simulated ORCA crowds in the same layout
  (``synthetic``).
* :mod:`predictor.model` — the network (``network``), the scorer's view of a scene (``scene``), batches of whole
  windows (``batching``), each recipe's rollout and loss (``paper``, ``improved``) and the one rollout entry
  (``rollout``: either recipe, one batch or a whole window set).
* :mod:`predictor.training` — settings (``config``), checkpoints, the scorer's cached training-time weights
  (``attention_cache``), the loop, and a run's metrics.json bookkeeping (``run_record``).
* :mod:`predictor.evaluation` — ADE/FDE and collisions (``metrics``), baselines, K samples' figures
  (``samples``), TrajNet++'s categories (``categories``), the metrics.json record (``record``), the results
  tables (``report``) and the attention study's statistics (``study``).
* :mod:`predictor.use` — prediction on your own files (``api``), TrajNet files (``trajnet``), exported models
  (``export``) and plots (``plotting``).
* :mod:`predictor.stage` — one whole stage 2 run (data, training, evaluation, metrics.json).

Imports go one way: data and model at the bottom, then training and evaluation, then use and stage.
"""
