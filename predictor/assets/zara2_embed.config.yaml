# Hydra config of the run that made this model. Its command line was
#   python -m pipelines.stage2_predict data.fold=zara2 predictor.fusion=embed seed=0 train.num_threads=1 train.progress_bar=False resume=True
# scorer fingerprint 5146fc278bc19330363dc516cfba5b021702dbcde86e2e6e18f7dc878a2563a8 (shipped as attention_rl/assets/scorer.pt when exported)
seed: 0
resume: true
scorer:
  path: null
train:
  lr: 0.001
  rmsprop_alpha: 0.99
  epochs: 6
  batch_windows: 16
  warmup_steps: 50
  grad_clip: 10.0
  loss_from_frame: 1
  device: cpu
  num_threads: 1
  checkpoint_dir: checkpoints
  attention_cache_dir: ${hydra:runtime.cwd}/.cache/attention
  eval_batch_windows: 256
  eval_max_pairs: 400000
  progress_bar: false
  optimizer: adamw
  weight_decay: 0.0001
  schedule: cosine
  min_lr_ratio: 0.01
  loss: rollout
  nll_weight: 0.01
  fde_weight: 0.0
  augment: reflect
  mirror_in_training: false
  patience: 0
eval:
  n_samples: 20
  plots: true
  trajectory_plots: 4
data:
  name: eth_ucy
  root: null
  fold: zara2
  obs_len: 8
  pred_len: 12
  dt: 0.4
  frame_step: null
  min_peds: 2
  cache_dir: ${hydra:runtime.cwd}/.cache/windows
predictor:
  name: social_lstm
  fusion: embed
  embedding_dim: 64
  hidden_dim: 128
  grid_size: 4
  neighborhood_size: 4.0
  dropout: 0.1
  log_sigma_min: -6.0
  log_sigma_max: 3.0
  rho_max: 0.9999
  frame: local
  cv_residual: true
  reflect_average: true
  still_speed: 0.05
  sampling: trajectory
recipe_name: improved
preset_name: paper
