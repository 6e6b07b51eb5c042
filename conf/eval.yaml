# Entry config of eval.py: `python eval.py ckpt_path=PATH dataset=...` or a baseline
# `python eval.py model=dbscan dataset=articulated`.
defaults:
  - _self_
  - dataset: articulated
  - model: ours_unsup
  - flow_source: precomputed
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
