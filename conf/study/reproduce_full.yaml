# `make reproduce`: the authors' training length (40 epochs, the train.yaml defaults) on
# larger generated data, 3 seeds for every learned row, the full alpha x tau grid. Sized for a
# GPU (add `trainer=gpu` to overrides.train): `--dry-run` estimates 33 days on 2 CPU cores.
# Interrupted runs are redone, finished ones kept.
defaults: [reproduction, _self_]

size: full
seeds: 3
other_seeds: 3

overrides:
  train:
    # the authors' learning rate with their training length (conf/model/ours_unsup.yaml
    # explains the default's 1e-3)
    - model.module.optimizer.lr=2.0e-4
  datasets:
    articulated:
      - dataset.datamodule.root=${paths.data_dir}/repro_full/articulated
      - dataset.datamodule.generate.scenes=480
    rooms:
      - dataset.datamodule.root=${paths.data_dir}/repro_full/rooms
      - dataset.datamodule.generate.scenes=300
    rooms_single_view:
      - dataset.datamodule.root=${paths.data_dir}/repro_full/rooms_single_view
      - dataset.datamodule.generate.scenes=300
    traffic:
      - dataset.datamodule.root=${paths.data_dir}/repro_full/traffic
      - dataset.datamodule.generate.scenes=200

pilot_c:
  steps: 2000
  batch_size: 8

sensitivity:
  alpha: [0.5, 0.7, 0.9, 0.99]
  tau: [0.5, 1.0, 2.0, 5.0]

complexity:
  nets: [epn, epn_global, pointconv, epn_authors]
  points: 512

estimate:
  # 40 epochs on the CPU (from the demo's ~50 s per 252-pair epoch, scaled by pairs and points;
  # the rooms and traffic pairs counted in both directions, as they train since the loader audit, docs/findings.md, Evaluation)
  train: {articulated: 14000, rooms: 80000, rooms_single_view: 80000, traffic: 120000}
  eval: {articulated: 60, rooms: 300, rooms_single_view: 300, traffic: 600}
  motion_probe: 1500
  complexity: 60
  data: {articulated: 300, rooms: 900, rooms_single_view: 900, traffic: 900}
  report: 120
