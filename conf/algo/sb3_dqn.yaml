# Stable-Baselines3 DQN with the attention features extractor, warm-started from imitation.
# Schemas: attention_rl.imitation.ImitationConfig and attention_rl.sb3_dqn.DQNConfig (seed: the top-level `seed`).
defaults:
  - /schema/algo/sb3_dqn
  - imitation: default
  - _self_

name: sb3_dqn
dqn:
  total_timesteps: 200000
  learning_rate: 0.001
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 100
  gamma: 0.9            # per meter at v_pref, converted to a per-step discount
  train_freq: 1
  gradient_steps: 1
  target_update_interval: 2000
  exploration_fraction: 0.25
  exploration_initial_eps: 0.5
  exploration_final_eps: 0.1
  max_grad_norm: 10.0
  warm_start_q_episodes: 300   # regress the Q network on the imitation network's look-ahead values first (0: off)
  warm_start_q_epochs: 40
  warm_start_q_lr: 0.001
  warm_start_q_centered_weight: 100.0  # the actions' offsets from the state's mean value count 100x (ranking)
  net_arch: [150, 100, 100]
  checkpoint_every_steps: 10000
