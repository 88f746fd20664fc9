# Default run of `python -m amtc.train`: the whole method (1 teacher x 4 goals, TD3 for both, trace BC, sparse adversarial rewards) at a small scale for 2 CPU cores. Short 60/90-step trials in the empty arena, held-out goals 2-5 m away (within reach of 90 steps). What makes it learn at this length (docs/training.md, "The default run, and why"): hindsight relabelling of the student's attempts (4 goals each), networks that read the state alone (the empty arena's map holds nothing the state does not) with a 64-64 head, so updates are cheap enough for 8 gradient steps per trial at batch 256 (16 for the student), car-frame features and the goal's bearing as inputs, a student that reads only pose-free inputs (what it learns at one start pose holds at every other) and learns from 10-step returns, TD targets clipped to the returns the sparse rewards allow, correlated (Ornstein-Uhlenbeck) exploration so teachers set goals in more directions than straight ahead, and BC on the teachers' goal-relabelled traces.
episodes: 720
game:
  layout: empty
  teacher_steps: 60
  student_steps: 90
network:
  preset: light
  head: [64, 64]
  car_frame: true
  goal_bearing: true
  egocentric: true
  map_view: none
td3:
  batch_size: 256
  buffer_size: 200000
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
  racetrack_goals: 20
  test_goals: 50
  test_racetrack_goals: 20
  max_steps: 90
  max_goal_distance: 5.0
log:
  checkpoint_every_episodes: 100
