# Validation, test and the checkpoints use an exponential moving average of the network's
# weights (training steps, the online flow update and the consensus keep the current ones;
# save_weights_only checkpoints, which Lightning writes without callbacks, hold the current).
# Add it to the default callbacks: `python train.py callbacks=[default,weight_ema]`.
weight_ema:
  _target_: multibody.training.weight_ema.WeightEMA
  # average <- decay * average + (1 - decay) * weights after each optimizer step
  # (with the (1 + n) / (10 + n) warm-up); 0.98 averages over about 50 steps
  decay: 0.98
  # optimizer steps before the average starts (as the weights after step start_step + 1)
  start_step: 0
