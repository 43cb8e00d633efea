# @package _global_
# Re-creates the shipped demo teacher (semavoid/assets/demo_teacher.pt): a TinyCNN fitted, without masks, to the
# classical Hessian teacher on the synthetic scenes. Then: cp <run dir>/student.pt semavoid/assets/demo_teacher.pt
defaults:
  - override /teacher: hessian
  - override /student: tiny_cnn

task_name: fit_demo_teacher
data:
  avoid: []
optim:
  lr: 2.0e-3
  warmup_steps: 100
  plateau_patience: 5
trainer:
  max_steps: 2000
  val_check_interval: 250
  limit_val_batches: 4
