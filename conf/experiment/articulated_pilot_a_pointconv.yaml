# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml): pilot study (a), the
# supervised model with the non-equivariant backbone (model/net=pointconv) trained on the first
# frames only: frame 0 as the first frame of every pair, in every split (view_pairs: its own
# test is on those pairs too) and in the training split (train_view_pairs, which the dataset
# config sets to all its pairs). eval.py then tests it on all frames
# (articulated_pilot_a_pointconv_all) and on randomly rotated ones
# (articulated_pilot_a_pointconv_so3).
# The study adds its size's data and budget (conf/study/reproduce_<size>.yaml).
#   python train.py experiment=articulated_pilot_a_pointconv
defaults:
  # the first-frame pairs of articulated_pilot_a_epn, with this row's net
  - articulated_pilot_a_epn
  - override /model/net: pointconv
