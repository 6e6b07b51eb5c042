# @package _global_
# The README's main job: the full unsupervised model on the small generated articulated
# dataset, sized for 2 CPU cores (about 15 minutes including data generation and test).
#   python train.py experiment=demo
defaults:
  - override /dataset: articulated
  - override /model: ours_unsup

tags: [demo]

model:
  module:
    optimizer:
      lr: 1.0e-3

trainer:
  max_epochs: 16
  max_time: "00:00:13:00"
