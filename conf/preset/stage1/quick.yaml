# @package _global_
# A few minutes on 2 cores: a short imitation and RL schedule, small evaluations
# (the RL or DQN part: preset/stage1/algo/quick_<algo>.yaml).
algo:
  imitation:
    episodes: 60
    epochs: 10
    compile: false      # compiling costs more than it saves on a schedule this short
    torch_threads: 0    # the run's num_threads
eval:
  every_episodes: 20
  val_episodes: 10
  test_episodes: 30
helper_process: false   # starting it costs more than it saves on a schedule this short
