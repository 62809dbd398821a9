# Stage 1: human-human attention value network trained in the ORCA crowd, scorer frozen and exported.
# python -m pipelines.stage1_rl [env=square_crossing] [algo=sb3_dqn] [preset=quick] [seed=1] [resume=true]
defaults:
  - schema/features   # attention_rl.features.FeatureSpec checks `features`
  - _self_
  - env: circle_crossing
  - algo: sarl
  - preset: paper
  - preset/stage1@_global_: ${preset}
  - preset/stage1/algo@_global_: ${preset}_${algo}   # the preset's part for this algo
  - experiment: null   # a whole run's settings at once (conf/experiment/, e.g. experiment=real_crowds)
  - override hydra/launcher: parallel

seed: 0                 # drives numpy, torch, the environment and its action space
resume: false           # continue a killed run (same run dir) from its last checkpoint
num_threads: 1          # torch threads: the networks are small, one thread per run is fastest
helper_process: true    # a second process plays half of the demonstrations and of every validation and test
#                         (attention_rl/helper.py: the second core is idle there otherwise; the same figures)
features:               # the stage 1 / stage 2 feature contract (attention_rl.features.FeatureSpec)
  cell_count: 4
  cell_size: 1.0
  default_radius: 0.3
network:                # attention_rl.networks.ValueNetwork sizes (CrowdNav SARL)
  mlp1_dims: [150, 100]
  mlp2_dims: [100, 50]
  attention_dims: [100, 100, 1]
  mlp3_dims: [150, 100, 100, 1]
eval:
  every_episodes: 1000  # validation every N RL episodes
  val_episodes: 100
  test_episodes: 500
  select_best: true     # test and export the network of the best validation (else the last one)
  attention_gif: true   # one test episode drawn with each human's attention weight
  env: {}               # overrides of `env` for validation and test episodes (conf/experiment/real_crowds.yaml
  #                       tests on held-out recording time: env.replay.span)
plots: true

hydra:
  run:
    dir: outputs/stage1/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/stage1/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        exclude_keys: [resume]
