# The training strategy of the paper (cold start, online flow update, consensus) plus the
# usual checkpointing, progress and summary callbacks.
defaults:
  - model_checkpoint
  - cold_start_flow_ingest
  - online_flow_update
  - consensus_reweighting
  - rich_progress_bar
  - model_summary
  - learning_rate_monitor
  - _self_
