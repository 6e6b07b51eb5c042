# beta = exp(-tau ||R p + t - p'||) from the motion head weights l_seg; tau = model.tau
# (null disables it). No reweighting during warm-up, while the motion head is untrained.
consensus_reweighting:
  _target_: multibody.training.callbacks.ConsensusReweighting
  tau: ${model.tau}
  warmup_epochs: 2
