# Hydra config of the run that made this model. Its command line was
#   python -m pipelines.stage2_predict data.fold=eth predictor.fusion=embed train.num_threads=1
# scorer fingerprint 34ba6e7139466e63f86854ace288caa011c1f078b250460a2eb6cf12b29c6fbc (shipped as attention_rl/assets/scorer_rl600.pt when exported)
seed: 0
resume: false
scorer:
  path: null
train:
  lr: 0.003
  rmsprop_alpha: 0.99
  epochs: 30
  batch_windows: 16
  warmup_steps: 100
  grad_clip: 10.0
  loss_from_frame: 1
  device: cpu
  num_threads: 1
  checkpoint_dir: checkpoints
  attention_cache_dir: ${hydra:runtime.cwd}/.cache/attention
  eval_batch_windows: 256
  eval_max_pairs: 400000
  progress_bar: true
eval:
  n_samples: 20
  plots: true
  trajectory_plots: 4
data:
  name: eth_ucy
  root: null
  fold: eth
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
preset_name: paper
