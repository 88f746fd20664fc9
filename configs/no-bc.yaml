# Paper run: the no-BC baseline, 1 teacher x 4 goals with BC weight 0; for a GPU.
episodes: 10000
game:
  n_teachers: 1
  goals_per_teacher: 4
  teacher_steps: 250
  student_steps: 375
  layout: random
network:
  preset: paper
td3:
  batch_size: 512
  buffer_size: 5000
bc:
  weight: 0.0
  target: policy
eval:
  max_steps: 375
