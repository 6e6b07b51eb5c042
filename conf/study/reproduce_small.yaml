# `make reproduce-small`: every table and study at CPU size, about 90 minutes on 2 cores by the
# estimate printed at the start (the per-run seconds below; the 2026-12-17 run took 61 with
# the rooms at half their pairs, the 2026-12-18 one without caps 100 on a machine 1.3x slower
# per training step, sharing it with a test run), at most about 2 hours on a slower machine, where the caps
# stop runs. The articulated rows use
# the README demo's data (120 objects, its 70/10/20 split by category) and 4 of its 16 epochs
# (252 steps, at most 4 minutes): enough for the unsupervised objective to start training (its
# smoothness term switches on at step 125), which the 20-object, 60-step budget of the first
# version never reached. Rooms and traffic: 24 rooms, 20 street scans of 2048 points, 4 epochs
# (the rooms at most 6 minutes: both directions of each pair since the loader audit, 108
# pairs of 18 training rooms, 90 of 15 since the rooms validate on 15 % of their scenes;
# 2 minutes stopped them after 2 epochs, before the consensus of epoch 2 acted; the street
# scans at most 2). 3 seeds for the Table 2 learned rows, 1 for the others. The numbers show
# the method's behaviour at this budget, not the paper's.
#
# The wall-clock caps are guards above what the runs take on the reference machine (the
# articulated ours_unsup 1.3x, the rooms about 2x, the street scans about 2.5x): a run they
# stop trained as far as its machine's speed allowed, so the document's header names every
# such run; `time_caps=false` drops them (full epochs on any machine; it changes every training
# command, so a capped study's runs are retrained, not reused).
defaults: [reproduction, _self_]

size: small
seeds: 3
other_seeds: 1

overrides:
  train:
    - trainer.max_epochs=4
    # a wall-clock cap per run, so that the study's total stays bounded on a slower machine
    # (the document names the runs it stopped)
    - trainer.max_time=00:00:02:00
    # test the weights after the whole budget: at 4 epochs the unsupervised rows' validation
    # AP often peaks at epoch 0, before the online update (epoch 1) and the consensus
    # (epoch 2) act, so their best checkpoints were one network for half the ablation rows
    # (docs/findings.md, Evaluation, the small study at the demo's learning rate)
    - test_ckpt=last
  train_datasets:
    # 4 epochs of the demo's 504 pairs take ~3.3 minutes here
    articulated:
      - trainer.max_time=00:00:04:00
    # 4 epochs of 108 pairs (90 on rooms generated since the 15 % validation share): about
    # 2.5 (ours_sup) to 3.5 (ours_unsup) minutes on the reference
    # machine, from the 2026-12-17 run at half the pairs
    rooms:
      - trainer.max_time=00:00:06:00
    rooms_single_view:
      - trainer.max_time=00:00:06:00
  datasets:
    # the demo's data (data/articulated_small, shared with `make train`)
    articulated: []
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

pilot_a:
  # its training pairs are a sixth of the others' ((0, 1) only): 16 epochs = 176 steps
  budget:
    - trainer.max_epochs=16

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
  # traffic: 26-28 s per run on 2026-12-17 at half its pairs
  train: {articulated: 175, rooms: 200, rooms_single_view: 200, traffic: 60}
  eval: {articulated: 8, rooms: 15, rooms_single_view: 15, traffic: 15}
  motion_probe: 100
  complexity: 5
  data: {articulated: 30, rooms: 60, rooms_single_view: 60, traffic: 60}
  report: 60
