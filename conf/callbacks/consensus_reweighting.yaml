# beta = exp(-tau ||R p + t - p'||) weights l_seg; tau = model.tau (null disables it). No
# reweighting during warm-up, while the masks are untrained.
consensus_reweighting:
  _target_: multibody.training.callbacks.ConsensusReweighting
  tau: ${model.tau}
  warmup_epochs: 2
  # whose slot motions (R, t) the flow is measured against: flow, each slot's robust Kabsch
  # fit of the flow memory over the predicted masks after the reassignment of
  # multibody.motion.flow_motions (the options below; the same values as conf/motion/icp.yaml);
  # head, the motion head's (the paper's form)
  motions: flow
  reassign: true
  neighbours: 8
  fallback_residual: 0.1
  robust_iters: 5
  robust_scale: 0.02
