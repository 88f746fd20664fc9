# The default run in the paper's random obstacle layout, its networks reading a map window.
episodes: 360
game:
  layout: random
  teacher_steps: 60
  student_steps: 90
network:
  preset: light
  head: [64, 64]
  car_frame: true
  goal_bearing: true
  map_view: crop
td3:
  batch_size: 256
  buffer_size: 200000
  gradient_steps: 8
  student_gradient_steps: 16
  clip_targets: false
  exploration_sigma: 0.5
  exploration_correlation: 0.9
bc:
  weight: 2.0
  target: trace
her:
  goals: 4
eval:
  every_episodes: 40
  train_goals: 50
  racetrack_goals: 20
  test_goals: 50
  test_racetrack_goals: 20
  max_steps: 90
  max_goal_distance: 5.0
  hard_goals: 50
log:
  checkpoint_every_episodes: 100
