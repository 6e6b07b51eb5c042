# Entry config of scripts/export_flow.py: fit a cold-start flow source once on a multi-frame
# dataset and write its flow as <root>/flow_preds/<method>/ (OGC's layout), which train.py and
# eval.py then read with flow_source.method=<method>:
#   python scripts/export_flow.py dataset=articulated dataset.datamodule.root=data/articulated_300
# Two shards side by side halve the time on 2 cores: shard=0 and shard=1 with num_shards=2 and
# extras.num_threads=1, on data that is there already (a shard does not generate it beside
# another). Scenes already written are skipped (a killed export resumes); the settings that
# fitted them are kept in flow_preds/<method>.source.json, and other settings are refused there.
defaults:
  - dataset: articulated
  - flow_source: neural_prior
  - paths: default
  - extras: default
  - hydra: default
  - _self_

task_name: export_flow
seed: 0
# the flow_preds folder it writes; must differ from the data's own flow_method
method: neural_prior
splits: [train, val, test]
# this process fits every num_shards-th scene from shard
shard: 0
num_shards: 1
# pairs fitted at once
batch_size: 16
# refit scenes whose file exists
overwrite: false

hydra:
  run:
    # two shards started in the same second must not share a folder
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}_shard${shard}
