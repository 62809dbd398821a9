# SARL on a lighter schedule (issue 24): 20 TD minibatches per RL episode for CrowdNav's 100, the target network
# updated every 250 episodes for its 50 (as many minibatches per target network). About 31 minutes for the
# paper-scale run on 2 cores (the learner is compute-bound: bench.stage1 --batches 20); seed 0 tested as well as
# CrowdNav's schedule (success 0.990, collision 0.010 on 500 test episodes; results/stage1/b20_target250_seed0).
# With 15 minibatches and the target every 50 episodes the policy does not learn (results/stage1/README.md).
defaults:
  - sarl
  - _self_

rl:
  batches_per_episode: 20
  target_update_episodes: 250
