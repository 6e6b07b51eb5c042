# best (by optimized_metric) and last checkpoints, written atomically by Lightning
model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch_{epoch:03d}"
  monitor: ${optimized_metric}
  mode: max
  save_last: true
  save_top_k: 1
  auto_insert_metric_name: false
  save_on_train_epoch_end: false
