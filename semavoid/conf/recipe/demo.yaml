# @package _global_
# The embedded CPU demo: self-distil the shipped TinyCNN teacher so that it avoids `person` on synthetic scenes.
# No downloads; a few minutes on 2 CPU cores. `data.avoid=[car]` switches the class.
# The loss is exactly the paper's; `loss=avoid_mass` adds the optional avoidance term (an ablation).
defaults:
  - override /teacher: demo_tiny
  - override /student: copy_of_teacher
  - override /loss: paper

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
