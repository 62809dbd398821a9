checkpoint: predictor/assets/zara2_none.pt
seed: 0
scorer:
  path: null
  check_fingerprint: true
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
  category_cache_dir: .cache/categories
  separation:
    distance: 0.25
    iterations: 20
  batch_windows: 256
  max_pairs: 400000
  device: cpu
  num_threads: 1
data:
  root: null
  fold: zara2
  obs_len: 8
  pred_len: 12
  dt: 0.4
  frame_step: null
  min_peds: 2
  cache_dir: ${hydra:runtime.cwd}/.cache/windows
  name: eth_ucy
