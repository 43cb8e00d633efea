# @package _global_
# The shared-backbone demo: the shipped tiny_shared teacher (one encoder, a keypoint head, a descriptor head) is
# self-distilled to avoid `person` on the synthetic scenes while its descriptors keep matching. No downloads; one
# CPU run trains the student and the naive ablation (descriptor weight 0, every parameter trained) and measures
# both, and the teacher, on an HPatches-layout set written from scikit-image photos (summary.json: teacher_/
# student_/naive_ mma@3 and mha@3, naive_on_mask, naive_kept_unmasked). `data.avoid=[car]` switches the class.
defaults:
  - override /teacher: demo_shared
  - override /student: copy_of_teacher
  - override /loss: preserve_descriptors

task_name: demo_shared
student:
  # only the keypoint head trains: the encoder and the descriptor head stay the teacher's bit for bit
  trainable: detection_head
loss:
  descriptor_weight: 0.0
optim:
  lr: 1.0e-3
  warmup_steps: 50
  plateau_patience: 10
trainer:
  max_steps: 400
  val_check_interval: 100
  limit_val_batches: 4
callbacks:
  overlays:
    every_n_validations: 2
summary:
  matching:
    photos: [astronaut, coffee, chelsea, rocket, camera]
    size: [320, 240]
    strength: 0.25
    seed: 0  # a fixed set, whatever the training seed
    max_keypoints: 1024
    nms: 3
    thresholds: [3.0]
ablations:
  # what descriptor preservation is measured against: the whole network trained on the keypoint loss alone
  naive: [loss.descriptor_weight=0.0, student.trainable=all]
