# @package _global_
# Re-creates the shipped shared-backbone teacher (semavoid/assets/demo_shared_teacher.pt): a tiny_shared network
# fitted, without masks, to a weightless teacher with descriptors (teacher=hessian_sift): the KL to the Hessian
# keypoint map plus loss.descriptor_weight x (1 - cos) to dense SIFT on every descriptor cell. The encoder and the
# keypoint head start from the shipped demo teacher (a TinyCNN already fitted to the Hessian map, same layers), so
# the steps go to the descriptor head. Then: cp <run dir>/student.pt semavoid/assets/demo_shared_teacher.pt
defaults:
  - override /teacher: hessian_sift
  - override /student: tiny_shared
  - override /loss: preserve_descriptors

task_name: fit_demo_shared_teacher
student:
  detector:
    trunk_weights: demo-teacher
data:
  avoid: []
loss:
  descriptor_weight: 1.0
optim:
  lr: 2.0e-3
  warmup_steps: 100
  plateau_patience: 5
trainer:
  max_steps: 1000
  val_check_interval: 250
  limit_val_batches: 4
callbacks:
  checkpoint:
    # the exported student is the checkpoint whose descriptors agree best with dense SIFT (val/kl still drives the LR)
    monitor: val/desc_cos
    mode: max
