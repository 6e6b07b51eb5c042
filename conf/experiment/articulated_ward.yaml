# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml):
# the classical baseline Ward linkage (training-free: it clusters the cold-start flow); Table 2.
# The study adds its size's data (conf/study/reproduce_<size>.yaml).
#   python eval.py experiment=articulated_ward
defaults:
  - override /dataset: articulated
  - override /model: ward
