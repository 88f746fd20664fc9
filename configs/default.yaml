# Default run of `python -m amtc.train`: the whole method at a small scale (about 10 minutes on 2 CPU cores): light network, empty arena, 60/90-step trials. Measured at this length, held-out success stays near its random level (5-15%); see README, Status.
episodes: 100
game:
  layout: empty
  teacher_steps: 60
  student_steps: 90
network:
  preset: light
td3:
  batch_size: 128
  buffer_size: 20000
  gradient_steps: 8
eval:
  every_episodes: 10
  train_goals: 20
  racetrack_goals: 10
  max_steps: 90
