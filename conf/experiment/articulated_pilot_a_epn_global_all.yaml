# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml): pilot study (a), the test of
# articulated_pilot_a_epn_global's network (model/net=epn_global) on all test pairs, the
# dataset's own. The study passes that run's tested checkpoint and adds its size's data.
#   python eval.py experiment=articulated_pilot_a_epn_global_all ckpt_path=<that checkpoint>
defaults:
  - override /dataset: articulated
  - override /model: ours_sup
  - override /model/net: epn_global
