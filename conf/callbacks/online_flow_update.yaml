# d_kl <- alpha d_kl + (1 - alpha) (U_s T^s o (M^s * P_k) - P_k); alpha = model.alpha
online_flow_update:
  _target_: multibody.training.callbacks.OnlineFlowUpdate
  alpha: ${model.alpha}
  start_epoch: 1
