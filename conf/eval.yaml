# Entry config of eval.py: `python eval.py ckpt_path=PATH dataset=...` or a baseline
# `python eval.py model=dbscan dataset=articulated`.
defaults:
  - _self_
  - dataset: articulated
  - model: ours_unsup
  - flow_source: precomputed
  - motion: icp
  - postprocess: none
  - callbacks: none
  - logger: csv
  - trainer: cpu
  - paths: default
  - extras: default
  - hydra: default
  - experiment: null

task_name: eval
tags: [dev]
seed: 10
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
