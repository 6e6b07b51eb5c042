# beta = exp(-tau ||R p + t - p'||) from the motion head weights l_seg; tau = model.tau
# (null disables it). No reweighting during warm-up, while the motion head is untrained.
consensus_reweighting:
  _target_: multibody.training.callbacks.ConsensusReweighting
  tau: ${model.tau}
  warmup_epochs: 2
  # slot: slot s's term of point i weighted by slot s's own agreement (the paper's eq.);
  # point: all of point i's terms by the agreement of the best-fitting part motion, so only
  # flow that no part motion explains loses weight (docs/findings.md, session 12)
  weighting: slot
