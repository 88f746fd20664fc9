# The paper's obstacles at CPU scale: the default run (1 teacher x 4 goals, 60/90-step trials, trace BC, hindsight relabelling, sparse adversarial rewards) in the random layout (five 2 x 2 m boxes, new ones every trial), its networks reading a 21 x 21-pixel (6.7 m) window of the map around the car, without the default's target clipping, pose-free inputs and 10-step returns (measured before them). Held-out goals 2-5 m away on fresh random layouts, and the racetrack; at the end, 50 harder goals 5-8 m away (150 steps each). About an hour on 2 CPU cores (docs/results.md).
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
