# Trajectories simulated by ORCA in the same file layout as ETH/UCY, so the pipeline runs without it
# (schemas: predictor.data.eth_ucy.DataConfig, predictor.data.synthetic.SyntheticConfig).
defaults:
  - /schema/data/synthetic
  - _self_

name: synthetic
root: ${hydra:runtime.cwd}/.cache/synthetic   # generated here on first use (kept, keyed by its config)
fold: eth
obs_len: 8
pred_len: 12
dt: 0.4
frame_step: null
min_peds: 2
cache_dir: ${hydra:runtime.cwd}/.cache/windows
synthetic:             # predictor.data.synthetic.SyntheticConfig (its other fields keep their defaults)
  scenes_per_file: 8
  humans_per_scene: 6
  circle_radius: 6.0
  square_width: 14.0
  sim_dt: 0.1
  frame_dt: 0.4
  frame_step: 10
  val_scenes: 2
  seed: 0
