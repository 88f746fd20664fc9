# The default's method in Gymnasium-Robotics' PointMaze (the UMaze; needs the maze extra).
episodes: 720
game:
  world: point_maze
  maze: UMaze
  teacher_steps: 100
  student_steps: 150
  success_radius: 0.45
network:
  preset: light
  head: [64, 64]
  map_view: none
td3:
  batch_size: 256
  buffer_size: 1000000
  gradient_steps: 8
  student_gradient_steps: 16
  clip_targets: true
  student_n_step: 10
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
  racetrack_goals: 0
  test_goals: 50
  test_racetrack_goals: 0
  max_steps: 150
log:
  checkpoint_every_episodes: 100
