checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: best-{step}
  monitor: val/kl
  mode: min
  save_last: true
  save_top_k: 1
  auto_insert_metric_name: false
avoidance:
  _target_: semavoid.callbacks.AvoidanceRate
  ks: ${metrics.ks}
  nms: ${metrics.nms}
  border: ${metrics.border}
  radius: ${metrics.kept_radius}
overlays:
  _target_: semavoid.callbacks.KeypointOverlays
  k: ${metrics.k}
  nms: ${metrics.nms}
  every_n_validations: 5
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
