# Your own recordings (schema: predictor.data.own_files.FilesConfig): every file of `dir` matching `patterns`,
# rows `frame ped x y` (meters after `homography`), windows cut by the same rule as ETH/UCY.
defaults:
  - /schema/data/files
  - _self_

name: files
dir: null              # the folder of your files (required by pipelines.evaluate)
patterns: ["*.txt", "*.csv", "*.ndjson"]   # *.ndjson: TrajNet++ scenes files (their track rows)
obs_len: 8
pred_len: 12
dt: 0.4                # seconds between the kept frames; the models are trained at 0.4
min_peds: 2            # evaluation windows need > 1 pedestrian present in all 20 frames (Social GAN's rule)
delimiter: auto        # auto (comma if the first line has one, else tabs/spaces) | tab | space | comma | one character
frame_step: null       # keep frames first_frame + k * frame_step (e.g. 12: 30 fps video at 0.4 s); null = all
frame_dt: null         # seconds per frame id unit, for resample_dt (e.g. "1/30")
resample_dt: null      # e.g. 0.4: interpolate each track at t0 + k * 0.4 s (time = frame * frame_dt), no extrapolation
homography: null       # path of a 3x3 matrix text file: world = H @ [x, y, 1] / third coordinate
