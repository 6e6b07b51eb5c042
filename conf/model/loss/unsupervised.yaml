# The paper's unsupervised objective: 10 x l_seg (consensus-weighted dynamic loss) +
# 0.1 x OGC smoothness + motion-head terms (rotation vs Kabsch, part-level distance, and a
# classification term over the 60 candidate rotations).
_target_: multibody.training.UnsupervisedLoss
seg_weight: 10.0
# per_slot: the paper's eq. 8 read literally, sum_s || M_s (T_s p - p') ||; mixture: OGC's
# || sum_s M_s (T_s p - p') || (what the authors' release runs). The free-logit probe prefers
# mixture with smooth_weight 0.1 on noisy flow, but the network trained with that pair
# collapsed in the tiny CI run (AP 0.006 after 6 epochs): docs/results.md
dynamic_form: per_slot
# OGC and the authors use 0.1; with the per-slot form 0.1 turns the masks uniform within 25
# steps (AP 0) while 0.01 trains (docs/results.md, "What we measured while tuning")
smooth_weight: 0.01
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
