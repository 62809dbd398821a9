# CrowdNav's crowd (crowdenv.env.EnvConfig is the schema: types and keys checked at composition, ranges by
# its __post_init__); conf/env/<scenario>.yaml sets the scenario and whatever differs from here.
defaults:
  - /schema/env
  - _self_

human_num: 5            # an int, or [lo, hi] for a crowd size drawn per episode
max_humans: 10          # padding of the observation
circle_radius: 4.0
square_width: 10.0
human_radius: 0.3
human_v_pref: 1.0
randomize_attributes: false
random_radius_range: [0.3, 0.5]   # used when randomize_attributes
random_v_pref_range: [0.5, 1.5]
human_goal_changing: false   # a human at its goal gets a new one (else it stops)
ego_radius: 0.3
ego_v_pref: 1.0
ego_visible: true       # humans react to the ego (it stands for a human); false = CrowdNav's invisible robot
kinematics: holonomic   # or unicycle
speed_samples: 5
rotation_samples: 16
max_rotation: 0.7853981633974483   # unicycle only: rotations span [-pi/4, pi/4]
time_step: 0.25
time_limit: 25.0
success_reward: 1.0
collision_penalty: -0.25
discomfort_dist: 0.2
discomfort_penalty_factor: 0.5
lookahead_humans: orca  # or constant_velocity
demo_safety_space: 0.15   # the ORCA demonstrator's extra radius
orca_radius_margin: 0.01  # CrowdNav adds 0.01 m to every radius given to RVO2
walls: []                 # optional obstacles: lists of [x, y] vertices, counter-clockwise
max_spawn_attempts: 1000
render_size: 480
orca:
  time_step: 0.25
  neighbor_dist: 10.0
  max_neighbors: 10
  time_horizon: 5.0
  time_horizon_obst: 5.0
