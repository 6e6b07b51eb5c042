# How test time and the Python API turn the predicted masks and the cold-start flow into
# per-part motions and a refined flow (multibody.motion.estimator): a robust Kabsch fit of
# every slot, every point moved by the slot motion that explains its flow (its cold-start
# flow kept where none does), then ICP against frame 2's points.
# Chosen on the generated articulated val split, 12 ordered pairs (docs/motion.md,
# `python benchmarks/motion.py --split val`): EPE3D 0.017 with a demo model's masks and
# 0.011 with the ground-truth ones, against the cold-start flow's 0.048.
_target_: multibody.motion.PartMotionEstimator
# kabsch: stop after the fit and reassignment; icp: correspondences among all of frame 2's
# points; oa_icp: OGC's object-aware ICP, among the frame-2 points of the same part only
method: icp
# move every point with the slot motion that explains its flow (else its neighbourhood's)
reassign: true
neighbours: 8
# scene units: a point that no slot motion explains within this keeps its cold-start flow
fallback_residual: 0.1
# ICP rounds (OGC: 20 in its first round of training) and the temperature of its soft
# nearest-neighbour correspondences (OGC: 0.01 scene units)
icp_iters: 20
temperature: 0.01
# robust (Cauchy-reweighted) Kabsch: rounds, and the smallest residual at which a point's
# weight halves (scene units)
robust_iters: 5
robust_scale: 0.02
