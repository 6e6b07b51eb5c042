# Entry config of train.py: `python train.py dataset=ogc_drsv model=ours_unsup`.
defaults:
  - _self_
  - dataset: articulated
  - model: ours_unsup
  - flow_source: precomputed
  - callbacks: default
  - logger: csv
  - trainer: cpu
  - paths: default
  - extras: default
  - hydra: default
  - experiment: null
  - hparams_search: null

task_name: train
tags: [dev]
seed: 10
# train, then test a checkpoint on the test split
train: true
test: true
# which checkpoint the test split sees: best (by optimized_metric on the val split) | last
# (the weights at the end of training, e.g. when the validation metric of a short run peaks
# before every part of the method has acted); metrics.json records its tested_epoch
test_ckpt: best
# resume from this checkpoint (a path, or "last" for <output_dir>/checkpoints/last.ckpt)
ckpt_path: null
# the metric that checkpointing, early stopping and sweeps optimise
optimized_metric: val/AP
