# The paper's unsupervised objective: 10 x l_seg (consensus-weighted dynamic loss) +
# 0.1 x OGC smoothness + motion-head terms (rotation vs Kabsch, part-level distance, and a
# classification term over the 60 candidate rotations).
_target_: multibody.training.UnsupervisedLoss
seg_weight: 10.0
# mixture: OGC's || sum_s M_s (T_s p - p') || (what the authors' release runs); per_slot: the
# paper's eq. 8 read literally, sum_s || M_s (T_s p - p') || (docs/results.md compares them)
dynamic_form: mixture
# OGC's and the authors' weight. With the per-slot dynamic form 0.1 turned the masks uniform
# within 25 steps (AP 0) and 0.01 was needed; with the mixture form 0.1 trains and its
# optimum segments better (docs/results.md, "What we measured while tuning")
smooth_weight: 0.1
smooth:
  _target_: multibody.training.SmoothnessConfig
  knn: ${dataset.scale.smooth_knn}
  knn_radius: ${dataset.scale.smooth_knn_radius}
  knn_weight: ${dataset.scale.smooth_knn_weight}
  ball: ${dataset.scale.smooth_ball}
  ball_radius: ${dataset.scale.smooth_ball_radius}
  ball_weight: ${dataset.scale.smooth_ball_weight}
rot_weight: 1.0
trans_weight: 1.0
rot_ce_weight: 0.1
