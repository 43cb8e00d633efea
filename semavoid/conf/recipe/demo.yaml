# @package _global_
# The embedded CPU demo: self-distil the shipped TinyCNN teacher so that it avoids `person` on synthetic scenes.
# No downloads; a few minutes on 2 CPU cores. `data.avoid=[car]` switches the class.
# Beside the paper's KL it turns on the optional avoidance term (loss=avoid_mass); `loss=paper` is the ablation.
defaults:
  - override /teacher: demo_tiny
  - override /student: copy_of_teacher
  - override /loss: avoid_mass

task_name: demo
optim:
  lr: 1.0e-3
  warmup_steps: 50
  plateau_patience: 10
trainer:
  max_steps: 600
  val_check_interval: 100
  limit_val_batches: 4
callbacks:
  overlays:
    every_n_validations: 2
