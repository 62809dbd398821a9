# @package _global_
# A few minutes on 2 cores: a short imitation and RL schedule, small evaluations.
algo:
  imitation:
    episodes: 60
    epochs: 10
  rl:
    episodes: 40
    epsilon_decay_episodes: 20
    batches_per_episode: 20
    target_update_episodes: 10
    log_every_episodes: 5
    checkpoint_every_episodes: 10
  dqn:
    total_timesteps: 1500
    learning_starts: 200
    target_update_interval: 200
    checkpoint_every_steps: 500
    warm_start_q_episodes: 10
    warm_start_q_epochs: 10
eval:
  every_episodes: 20
  val_episodes: 10
  test_episodes: 30
