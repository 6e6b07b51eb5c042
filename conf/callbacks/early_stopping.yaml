early_stopping:
  _target_: lightning.pytorch.callbacks.EarlyStopping
  monitor: ${optimized_metric}
  mode: max
  patience: 10
