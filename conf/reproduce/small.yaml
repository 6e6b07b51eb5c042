# `make reproduce-small`: every table and study at CPU size, at most 90 minutes on 2 cores
# (the estimate printed at the start sums the per-run seconds below). Smaller generated data
# than the README's demo (40 articulated objects, 24 rooms, 20 street scans of 2048 points),
# 3 seeds for the Table 2 learned rows, 1 for the others, and at most 4 epochs or 2 minutes of
# training per run. The numbers show the method's behaviour at this budget, not the paper's.
size: small
seeds: 3
other_seeds: 1

overrides:
  train:
    - trainer.max_epochs=4
    # a wall-clock cap per run, so that the study's total stays bounded on a slower machine
    - trainer.max_time=00:00:02:00
  datasets:
    articulated:
      - dataset.datamodule.root=${paths.data_dir}/repro_small/articulated
      - dataset.datamodule.generate.scenes=40
      # 20 train / 4 val / 16 test objects: a larger test split than the default 70/10/20,
      # so that AP on unseen categories is averaged over 64 pairs
      - +dataset.datamodule.generate.split_fractions=[0.5,0.1,0.4]
    rooms:
      - dataset.datamodule.root=${paths.data_dir}/repro_small/rooms
      - dataset.datamodule.generate.scenes=24
    rooms_single_view:
      - dataset.datamodule.root=${paths.data_dir}/repro_small/rooms_single_view
      - dataset.datamodule.generate.scenes=24
    traffic:
      - dataset.datamodule.root=${paths.data_dir}/repro_small/traffic
      - dataset.datamodule.generate.scenes=20
      # a quarter of the points: 8192-point scans cost 16x a 512-point object per step
      - dataset.scale.num_points=2048
      - +dataset.datamodule.generate.num_points=${dataset.scale.num_points}
      # twice the radius keeps ~77 neighbours per ball at a quarter of the density
      - dataset.scale.radius=2.0

pilot_c:
  steps: 150
  batch_size: 8

sensitivity:
  alpha: [0.5, 0.9]
  tau: [0.5, 2.0]

complexity:
  points: 512

renders:
  scenes: 3
  dpi: 80

estimate:
  train: {articulated: 135, rooms: 140, rooms_single_view: 140, traffic: 100}
  eval: {articulated: 10, rooms: 15, rooms_single_view: 15, traffic: 15}
  motion_probe: 100
  complexity: 5
  data: {articulated: 30, rooms: 60, rooms_single_view: 60, traffic: 60}
  report: 60
