# best (by optimized_metric, after each validation) and last checkpoints; the trainer's
# AtomicCheckpointIO writes every checkpoint atomically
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
  # both callbacks in this file write last.ckpt: overwrite it rather than add last-v1.ckpt, so
  # that last.ckpt is always the newest state (ckpt_path=last, multibody.load(run, "last"))
  enable_version_counter: false
# Mid-epoch recovery point: last.ckpt is also rewritten every `every_n_train_steps` optimizer
# steps, so a killed run resumed with `ckpt_path=last` repeats at most that many steps (it
# continues with the rest of the interrupted epoch). Each save writes the flow memory too
# (num_pairs x num_points x 12 bytes), hence not every step; null: epoch ends only.
resume_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  save_last: true
  save_top_k: 0
  every_n_train_steps: 1000
  enable_version_counter: false
