# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml):
# the classical baseline DBSCAN (training-free: it clusters the cold-start flow); Table 4
# (KITTI-SF analogue).
# The study adds its size's data (conf/study/reproduce_<size>.yaml).
#   python eval.py experiment=traffic_dbscan
defaults:
  - override /dataset: traffic
  - override /model: dbscan
