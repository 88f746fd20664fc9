# Smoke test: every code path of training in under a minute; learns nothing.
episodes: 4
game:
  teacher_steps: 40
  student_steps: 30
collector:
  num_envs: 2
  warmup_episodes: 1
network:
  preset: light
  car_frame: true
td3:
  batch_size: 16
  buffer_size: 1000
  exploration_sigma: 0.5
  exploration_correlation: 0.9
eval:
  every_episodes: 1
  train_goals: 4
  racetrack_goals: 2
  test_goals: 2
  test_racetrack_goals: 1
  max_steps: 30
  hard_goals: 2
  hard_max_steps: 40
log:
  checkpoint_every_episodes: 1
  progress_bar: false
