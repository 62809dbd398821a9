features:
  cell_count: 4
  cell_size: 1.0
  channels:
  - occupancy
  - mean_vx
  - mean_vy
  default_radius: 0.3
  frame_rule: velocity_else_last_heading
  speed_eps: 0.001
seed: 0
resume: false
num_threads: 1
helper_process: true
network:
  mlp1_dims:
  - 150
  - 100
  mlp2_dims:
  - 100
  - 50
  attention_dims:
  - 100
  - 100
  - 1
  mlp3_dims:
  - 150
  - 100
  - 100
  - 1
eval:
  every_episodes: 1000
  val_episodes: 100
  test_episodes: 500
  select_best: true
  attention_gif: true
  env: {}
plots: true
env:
  scenario: circle_crossing
  human_num: 5
  max_humans: 10
  circle_radius: 4.0
  square_width: 10.0
  human_radius: 0.3
  human_v_pref: 1.0
  randomize_attributes: false
  random_radius_range:
  - 0.3
  - 0.5
  random_v_pref_range:
  - 0.5
  - 1.5
  human_goal_changing: false
  ego_radius: 0.3
  ego_v_pref: 1.0
  ego_visible: true
  kinematics: holonomic
  speed_samples: 5
  rotation_samples: 16
  max_rotation: 0.7853981633974483
  time_step: 0.25
  time_limit: 25.0
  success_reward: 1.0
  collision_penalty: -0.25
  discomfort_dist: 0.2
  discomfort_penalty_factor: 0.5
  lookahead_humans: orca
  orca:
    time_step: 0.25
    neighbor_dist: 10.0
    max_neighbors: 10
    time_horizon: 5.0
    time_horizon_obst: 5.0
  orca_radius_margin: 0.01
  demo_safety_space: 0.15
  walls: []
  max_spawn_attempts: 1000
  render_size: 480
  replay:
    recordings:
    - uni_examples
    - crowds_zara03
    mode: replay
    ego: robot
    react_distance: null
    fold: null
    data_root: null
    rotate: true
    min_ego_travel: 3.0
    min_ego_time: 5.0
    max_episode_draws: 200
    span:
    - 0.0
    - 1.0
  crowd:
    speeds: scenario
    recordings:
    - uni_examples
    - crowds_zara03
    standing_speed: 0.15
    standing_share: null
    group_share: 0.0
    group_size:
    - 2
    - 3
    group_spacing: 0.75
    data_root: null
algo:
  name: sarl
  imitation:
    episodes: 3000
    epochs: 50
    lr: 0.001
    optimizer: adam
    momentum: 0.9
    batch_size: 100
    gamma: 0.9
    log_every_epochs: 1
    random_action_prob: 0.0
    compile: true
    torch_threads: 2
  rl:
    episodes: 10000
    epsilon_start: 0.5
    epsilon_end: 0.1
    epsilon_decay_episodes: 5000
    lr: 0.001
    optimizer: sgd
    momentum: 0.9
    gamma: 0.9
    capacity: 100000
    batches_per_episode: 20
    batch_size: 100
    target_update_episodes: 250
    mask_terminal_lookahead: true
    timeout_terminal: true
    log_every_episodes: 10
    checkpoint_every_episodes: 100
    torch_threads: 1
    actor_process: true
    compile: true
preset_name: paper
