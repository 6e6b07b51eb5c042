# Entry config of train.py: `python train.py dataset=ogc_drsv model=ours_unsup`.
defaults:
  - _self_
  - dataset: articulated
  - model: ours_unsup
  - flow_source: precomputed
  - motion: icp
  - postprocess: none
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
# Two quirks of OGC's evaluation code, reproduced bit for bit when true (off: the protocol as
# stated; both differ from it only on some inputs, multibody/metrics/segmentation.py):
# ogc_confidence_indexing: a prediction's confidence read over another slot's points once the
#   ignore rule dropped an earlier slot (ignore_npoint_thresh > 0: KITTI-SF);
# ogc_pair_label_compression: an object absent from a frame but present in its partner, with a
#   label below the frame's largest, counts as an empty GT row (IoU 0) in that frame's mIoU
#   (threshold 0: e.g. OGC-DRSV).
metrics:
  ogc_confidence_indexing: false
  ogc_pair_label_compression: false
# the metric that checkpointing and sweeps optimise
optimized_metric: val/AP
