_target_: lightning.pytorch.trainer.Trainer
default_root_dir: ${paths.output_dir}
min_epochs: 1
max_epochs: 40
accelerator: cpu
devices: 1
check_val_every_n_epoch: 1
log_every_n_steps: 10
deterministic: false
gradient_clip_val: 1.0
# lets train.py stop by wall-clock ("DD:HH:MM:SS"), e.g. for the 15-minute demo budget
max_time: null
num_sanity_val_steps: 0
enable_progress_bar: true
# checkpoints go to a temp file next to the target, are fsynced, then renamed over it: a
# kill during a save leaves the previous last.ckpt intact (multibody/training/checkpoint_io.py)
plugins:
  - _target_: multibody.training.checkpoint_io.AtomicCheckpointIO
