# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml):
# the classical baseline sparse subspace clustering (training-free: it clusters the cold-start
# flow); Table 3 (OGC-DR analogue).
# The study adds its size's data (conf/study/reproduce_<size>.yaml).
#   python eval.py experiment=rooms_ssc
defaults:
  - override /dataset: rooms
  - override /model: ssc
