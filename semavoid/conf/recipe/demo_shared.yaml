# @package _global_
# The shared-backbone demo: the shipped tiny_shared teacher (one encoder, a keypoint head, a descriptor head) is
# self-distilled to avoid `person` on the synthetic scenes while its descriptors keep matching: the paper's masked
# KL plus descriptor preservation (loss=preserve_descriptors: 1 x (1 - cos) to the teacher's dense descriptors off
# the mask). The command is a sweep over ablation=none,naive: the run, then the naive ablation (ablation/naive.yaml:
# descriptor weight 0, every parameter trained), each measured with the teacher on an HPatches-layout set written
# from scikit-image photos, their table in <sweep dir>/ablations.md. No downloads; about 10 minutes on 2 CPU cores.
# `data.avoid=[car]` switches the class; `ablation=none` sweeps the main run alone, `hydra.mode=RUN` runs it as a
# plain run in hydra.run.dir.
defaults:
  - override /teacher: demo_shared
  - override /student: copy_of_teacher
  - override /loss: preserve_descriptors

task_name: demo_shared
student:
  # trainable=detection_head (encoder and descriptors bit-identical) avoids less on this tiny keypoint head
  trainable: all
optim:
  lr: 1.0e-3
  warmup_steps: 50
  plateau_patience: 10
trainer:
  max_steps: 1000
  val_check_interval: 250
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
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      ablation: none,naive
  sweep:
    subdir: ${hydra.runtime.choices.ablation}  # <sweep dir>/none (the main run), <sweep dir>/naive
