# @package _global_
# A row of the reproduction study (conf/study/reproduction.yaml): pilot study (a), the test of
# articulated_pilot_a_epn_global's network on all test pairs, each pair under a random SO(3)
# rotation of its own (multibody.data.common.random_rotation, drawn from the run's seed and the
# pair's index, so that a rerun tests the same rotations). The study passes that run's tested
# checkpoint and adds its size's data.
#   python eval.py experiment=articulated_pilot_a_epn_global_so3 ckpt_path=<that checkpoint>
defaults:
  # the rotated test pairs of articulated_pilot_a_epn_so3, with this row's net
  - articulated_pilot_a_epn_so3
  - override /model/net: epn_global
