# lightning.Trainer arguments. Validation every val_check_interval steps on limit_val_batches batches.
accelerator: auto
devices: 1
max_steps: 60000
val_check_interval: 100
check_val_every_n_epoch: null
limit_val_batches: 15
precision: 32
log_every_n_steps: 20
num_sanity_val_steps: 0
enable_progress_bar: true
