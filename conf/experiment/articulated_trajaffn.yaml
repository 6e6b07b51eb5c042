# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml):
# the classical baseline trajectory affinity (training-free: it clusters the cold-start flow);
# Table 2.
# The study adds its size's data (conf/study/reproduce_<size>.yaml).
#   python eval.py experiment=articulated_trajaffn
defaults:
  - override /dataset: articulated
  - override /model: trajaffn
