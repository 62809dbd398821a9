# Hydra config of the run that made this model. Its command line was
#   python -m pipelines.stage2_predict data.fold=hotel predictor.fusion=none
train:
  lr: 0.001
  epochs: 6
  batch_windows: 16
  warmup_steps: 50
  grad_clip: 10.0
  device: cpu
  num_threads: 1
  checkpoint_dir: checkpoints
  attention_cache_dir: ${hydra:runtime.cwd}/.cache/attention
  progress_bar: true
  eval_batch_windows: 256
  eval_max_pairs: 400000
  optimizer: adamw
  weight_decay: 0.0001
  schedule: cosine
  min_lr_ratio: 0.01
  loss: rollout
  nll_weight: 0.01
  collision_weight: 1.0
  collision_distance: 0.2
  augment: reflect
modes:
  k: 20
  hidden: 128
  epochs: 40
  lr: 0.002
  batch: 256
  weight_decay: 0.0
  eps: 0.05
  ce_weight: 0.1
  scale: true
  kde_weight: 1.0
  from_checkpoint: null
seed: 0
study_cell: null
resume: false
scorer:
  kind: trained
  path: null
  seed: 0
  temperature: 1.0
  nearest_k: 5
eval:
  n_samples: 20
  best_of: pedestrian
  sampled_cv:
    heading_std_deg: null
    speed_log_std: null
  per_type: true
  categories:
    static_threshold: 1.0
    linear_threshold: 0.5
    inter_pos_range: 15.0
    inter_dist_thresh: 5.0
    grp_dist_thresh: 0.8
    grp_std_thresh: 0.2
  category_workers: 2
  category_cache_dir: ${hydra:runtime.cwd}/.cache/categories
  separation:
    distance: 0.25
    iterations: 20
  plots: true
  trajectory_plots: 4
data:
  root: null
  fold: hotel
  obs_len: 8
  pred_len: 12
  dt: 0.4
  frame_step: null
  min_peds: 2
  cache_dir: ${hydra:runtime.cwd}/.cache/windows
  eth_version: sgan
  name: eth_ucy
predictor:
  fusion: none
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
  modes: 0
  mode_steps: 12
  mode_hidden: 128
  social_motion: true
  mode_scale: false
  crowd_dim: 50
  finetune_scorer: true
  denoise_last: 5
  name: social_lstm
recipe_name: improved
preset_name: paper
