# The second world: Gymnasium-Robotics' PointMaze (the UMaze, MuJoCo; pip install -e ".[maze]"), played as the default plays the car: 1 teacher x 4 goals, 100-step drives, 150-step attempts (the ball covers up to 7.5 m in 150 steps; the UMaze's longest way round is about 7 m), trace BC, hindsight relabelling, sparse adversarial rewards, state-only 64-64 networks (the ball has no heading, so no body-frame features). Success within 0.45 m, as PointMaze's own. Held-out and test goals: free points of the maze at least 2 m from their start, reachable round its walls (docs/world.md). The replay buffer keeps the whole run (1,000,000 transitions; each student transition is stored 5 times with relabelling): with 200,000 it held only the last ~100 episodes and the student fell from 0.84 to 0.54 held-out success after episode 440 (docs/results.md).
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
