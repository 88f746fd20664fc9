# Default run of `python -m amtc.train`: the whole method (1 teacher x 4 goals, TD3 for both, trace BC) at a small scale, about 10 minutes on 2 CPU cores. Short 60/90-step trials in the empty arena, held-out goals 2-5 m away (within reach of 90 steps). Three choices make learning visible at this length (docs/training.md, "The default run, and why"): car-frame features in the light network, correlated (Ornstein-Uhlenbeck) exploration so teachers set goals in more directions than straight ahead, and BC on the teachers' goal-relabelled traces.
episodes: 400
game:
  layout: empty
  teacher_steps: 60
  student_steps: 90
network:
  preset: light
  car_frame: true
td3:
  batch_size: 128
  buffer_size: 20000
  gradient_steps: 2
  exploration_sigma: 0.5
  exploration_correlation: 0.9
bc:
  weight: 2.0
  target: trace
eval:
  every_episodes: 40
  train_goals: 50
  racetrack_goals: 20
  max_steps: 90
  max_goal_distance: 5.0
log:
  checkpoint_every_episodes: 100
