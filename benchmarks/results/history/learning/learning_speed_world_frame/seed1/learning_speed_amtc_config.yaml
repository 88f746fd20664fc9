version: 1
seed: 1
device: auto
threads: 1
episodes: 720
env_steps: null
game:
  n_teachers: 1
  goals_per_teacher: 4
  teacher_steps: 60
  student_steps: 90
  success_radius: 1.0
  student_success_reward: 5.0
  student_failure_reward: 0.0
  teacher_success_reward: -5.0
  teacher_failure_reward: 5.0
  layout: empty
  n_boxes: 5
  box_gap: 1.5
  goal_offset: null
  curriculum: teachers
collector:
  num_envs: 8
  warmup_episodes: 8
  processes: 1
td3:
  gamma: 0.99
  tau: 0.005
  lr: 0.0003
  policy_noise: 0.1
  noise_clip: 0.2
  policy_delay: 2
  exploration_sigma: 0.5
  exploration_correlation: 0.9
  batch_size: 256
  buffer_size: 200000
  gradient_steps: 8
  student_gradient_steps: 16
  clip_targets: true
network:
  preset: light
  conv_channels: null
  kernels: null
  strides: null
  head:
  - 64
  - 64
  map_pool: null
  car_frame: true
  goal_bearing: true
  map_view: none
  crop: null
bc:
  weight: 2.0
  target: trace
her:
  goals: 4
  traces: false
eval:
  every_episodes: 40
  train_goals: 50
  racetrack_goals: 20
  seed: 12345
  max_steps: 90
  max_goal_distance: 5.0
log:
  tensorboard: true
  checkpoint_every_episodes: 100
  progress_bar: false
