# Paper run: 2 teachers x 2 goals, BC on the teachers' policies; paper settings, for a GPU.
episodes: 10000
game:
  n_teachers: 2
  goals_per_teacher: 2
  teacher_steps: 250
  student_steps: 375
  layout: random
network:
  preset: paper
td3:
  batch_size: 512
  buffer_size: 5000
bc:
  weight: 1.0
  target: policy
eval:
  max_steps: 375
