# semavoid's root config. Groups: data, teacher, student, loss, optim, trainer, callbacks, logger; recipes in
# recipe/ (+recipe=NAME) override them. Every section is validated at start-up (unknown keys fail loudly).
defaults:
  - data: synthetic
  - teacher: demo_tiny
  - student: copy_of_teacher
  - loss: paper
  - optim: paper
  - trainer: default
  - callbacks: default
  - logger: csv
  - _self_

seed: 0
task_name: train
# Resume: a checkpoint path, or "last" for <output_dir>/checkpoints/last.ckpt (with hydra.run.dir=<the old run>).
ckpt_path: null
export_student: true
# Keep the frozen teacher's weights in checkpoints too (off: checkpoints hold the student only).
save_teacher: false

paths:
  output_dir: ${hydra:runtime.output_dir}

metrics:
  ks: [16, 32, 64, 128, 256]
  k: 64
  nms: 5
  border: 0
  kept_radius: 2.0

# On-device training augmentation (kornia); all off, as in the paper.
augment:
  hflip: 0.0
  vflip: 0.0
  jitter: 0.0

summary:
  max_batches: null

hydra:
  run:
    dir: outputs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${task_name}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
