# ETH/UCY in meters at 2.5 fps (schema: predictor.data.eth_ucy.DataConfig).
defaults:
  - /schema/data/eth_ucy
  - _self_

name: eth_ucy
root: null             # null = $ETH_UCY_ROOT, else the md5-checked copy shipped in predictor/datasets/eth_ucy
fold: eth              # eth | hotel | univ | zara1 | zara2 (leave-one-scene-out) | all (every scene, for own data)
obs_len: 8
pred_len: 12
dt: 0.4
frame_step: null       # frame ids between kept frames; null = inferred (10 for ETH/UCY)
min_peds: 2            # Social GAN's rule: more than one pedestrian present in all 20 frames
eth_version: sgan      # ETH's files (its test scene, and its parts of every other fold's train/val): sgan (Social
#                        GAN's, the literature's protocol; resampled every 10 frame ids, so its time runs 1.67x fast at
#                        0.4 s a step) | original (BIWI's annotation, every 6th frame: 0.4 s a step, the true clock)
cache_dir: ${hydra:runtime.cwd}/.cache/windows
