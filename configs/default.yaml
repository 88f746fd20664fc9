# Default run of `python -m amtc.train`: a short CPU run (minutes on a laptop) that shows the student learning; light network, empty arena, short trials.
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
