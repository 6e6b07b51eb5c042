# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml):
# the classical baseline Ward linkage (training-free: it clusters the cold-start flow); Table 3
# (OGC-DRSV analogue).
# The study adds its size's data (conf/study/reproduce_<size>.yaml).
#   python eval.py experiment=rooms_single_view_ward
defaults:
  - override /dataset: rooms_single_view
  - override /model: ward
