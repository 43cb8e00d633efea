# Several GPUs on one node: semavoid trainer=ddp trainer.devices=N
defaults:
  - default
accelerator: gpu
devices: 2
strategy: ddp
precision: 16-mixed
