# Fill the flow memory before training from the top-level flow_source (flow_source=precomputed,
# neural_prior, or noisy_gt for controlled experiments only).
cold_start_flow_ingest:
  _target_: multibody.training.callbacks.ColdStartFlowIngest
  source: ${flow_source}
  batch_size: 16
