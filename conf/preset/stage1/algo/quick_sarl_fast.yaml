# @package _global_
# The quick preset's RL schedule for algo=sarl_fast (the quick schedule is already light).
algo:
  rl:
    episodes: 40
    epsilon_decay_episodes: 20
    batches_per_episode: 20
    compile: false      # compiling costs more than it saves on a schedule this short
    target_update_episodes: 10
    log_every_episodes: 5
    checkpoint_every_episodes: 10
