# Offline by default on machines without network: WANDB_MODE=offline, then `wandb sync`.
wandb:
  _target_: lightning.pytorch.loggers.wandb.WandbLogger
  save_dir: ${paths.output_dir}
  offline: true
  id: null
  anonymous: null
  project: multibody
  log_model: false
  prefix: ""
  group: ${task_name}
  tags: ${tags}
  job_type: ""
