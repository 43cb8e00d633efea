# @package _global_
# The paper: DeDoDe-L teacher and student (student initialised from the teacher), COCO 2017 person masks
# (images with >= 1% person pixels), KL(masked teacher || student), AdamW lr 5e-4 wd 1e-4, 500-step warm-up from
# 1e-9, validation KL every 100 steps on 15 batches, lr x0.5 after 30 validations without improvement, 60k steps,
# batch 14, AMP. Needs COCO (data.root / data.annotations, or $COCO_ROOT) and the DeDoDe-L weights (see README).
defaults:
  - override /data: coco
  - override /teacher: dedode_l
  - override /student: copy_of_teacher
  - override /loss: paper
  - override /optim: paper
  - override /trainer: gpu

task_name: misanthrope_dedode
data:
  avoid: [person]
  min_fraction: 0.01
  size: 512
  batch_size: 14
trainer:
  max_steps: 60000
  val_check_interval: 100
  limit_val_batches: 15
metrics:
  # budgets of the paper's avoidance curve (VOC, 1k-20k keypoints) that fit a 512x512 crop
  ks: [1000, 2000, 5000, 10000]
  k: 1000
  nms: 3
callbacks:
  overlays:
    every_n_validations: 10
