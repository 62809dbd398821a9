# @package _global_
# The quick preset's DQN schedule for algo=sb3_dqn.
algo:
  dqn:
    total_timesteps: 1500
    learning_starts: 200
    target_update_interval: 200
    checkpoint_every_steps: 500
    warm_start_q_episodes: 10
    warm_start_q_epochs: 10
