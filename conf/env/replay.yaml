# Recorded pedestrians as the crowd (crowdenv.replay.ReplayEnv, gymnasium id crowdenv/Replay-v0): each episode a
# clip of an ETH/UCY recording that is no fold's test scene, the humans replayed or driven by ORCA from their
# recorded start to their recorded goal (crowdenv.recordings.ReplayConfig is the schema of `replay`).
defaults:
  - base
  - _self_

scenario: replay
max_humans: 20          # the observation's humans: the 20 nearest the ego when more are present
time_limit: 25.0
replay:
  recordings: [uni_examples, crowds_zara03]   # training-only in every fold
  mode: replay          # replay (recorded positions, interpolated to the step; nobody reacts) | react (our ORCA
  #                       from each one's recorded start to its recorded goal at its recorded mean speed)
  ego: robot            # robot (CrowdNav's start and goal across the scene) | pedestrian (one recorded
  #                       pedestrian's start and goal; it leaves the crowd)
  react_distance: null  # react only: m; null = every human reacts from its start, else once the ego came this near
  fold: null            # the stage 2 fold a run belongs to (needed to use a recording some fold tests on)
  data_root: null       # null: ETH_UCY_ROOT, else the copy shipped with the project
  eth_version: sgan     # biwi_eth from Social GAN's file (its time 1.67x fast) | original (BIWI's, the true clock)
  rotate: true          # each episode's scene turned by a random angle about its centre
  min_ego_travel: 3.0   # m a pedestrian ego must walk in its clip
  min_ego_time: 5.0     # s a pedestrian ego stays in the scene
  max_episode_draws: 200
  span: [0.0, 1.0]      # the fractions of each recording's time clips come from (nobody outside reaches an episode)
