# AdamW (wd 1e-4), 500-step linear warm-up 1e-9 -> 5e-4, lr x0.5 after 30 validations without improvement.
lr: 5.0e-4
weight_decay: 1.0e-4
betas: [0.9, 0.999]
warmup_steps: 500
warmup_start_lr: 1.0e-9
plateau_factor: 0.5
plateau_patience: 30
plateau_threshold: 1.0e-4
min_lr: 0.0
# steps by which a cosine decay (after the warm-up) brings the lr to min_lr; 0 = none, as in the paper
decay_steps: 0
