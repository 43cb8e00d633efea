# @package _global_
# Real footage: self-distil the shipped TinyCNN teacher so that it avoids the people walking through a static-camera
# video (OpenCV's vtest.avi by default; data.video=PATH for another). Masks by background subtraction (data=video);
# trained on the early frames, summarised on held-out later frames (docs/real_footage.md has the measured figures).
defaults:
  - override /data: video
  - override /teacher: demo_tiny
  - override /student: copy_of_teacher
  - override /loss: avoid_mass

task_name: pedestrians
data:
  resize: 256           # frames are written at the crop scale: reading them back costs little
loss:
  # w * log(1 + m / 1e-3) on the student's mass m on people: its push does not fade as m shrinks, which keeps the
  # tail of the curve (k = 256-512) off the people as well as the top-64
  mass_form: log
  mass_weight: 2.0
  # hold the teacher's logits around its top-256 keypoints off the people: the KL alone lets the weaker of them
  # drift while the mass term reshapes the network
  preserve_weight: 10.0
  preserve_keypoints: 256
  # keep each of the teacher's top-128 keypoints off the people the maximum of its 5x5 window by 0.25 logits: the
  # weaker ones sit beside a stronger peak, and a tilt of a fraction of a logit moves them onto its shoulder
  peak_weight: 2.0
  peak_keypoints: 128
  peak_margin: 0.25
  train_dilate: 1       # background-subtraction edges are a pixel off: keep keypoints clear of them
metrics:
  ks: [16, 32, 64, 128, 256, 512]
optim:
  lr: 1.0e-3
  warmup_steps: 50
  plateau_patience: 10
  decay_steps: 400      # cosine to 0 at the last step: the student settles instead of ending on a noisy step
trainer:
  max_steps: 400
  val_check_interval: 50
  limit_val_batches: 4
callbacks:
  checkpoint:
    monitor: val/loss   # the whole objective: val/kl alone rises as the student leaves the people
  overlays:
    every_n_validations: 2
