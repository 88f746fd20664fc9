# Template for a world of one's own (docs/world.md): the default's method, no car-only keys.
episodes: 200
game:
  teacher_steps: 60       # a teacher's drive, in steps of your world's time_step
  student_steps: 90       # a student's attempt
  success_radius: 1.0     # a goal is reached within this distance (m)
network:
  preset: light
  head: [64, 64]
  map_view: none          # the state alone; a map view (e.g. local) when obstacles matter
  car_frame: false        # true, with goal_bearing and egocentric, when your body has a heading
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
  every_episodes: 20
  train_goals: 50
  racetrack_goals: 0      # the racetrack is the car's
  test_goals: 50
  test_racetrack_goals: 0
  max_steps: 90           # as student_steps
log:
  checkpoint_every_episodes: 100
