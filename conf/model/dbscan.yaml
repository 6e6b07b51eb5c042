# Classical baseline: sklearn DBSCAN on [xyz, flow_weight * flow] of frame 1 (the cold-start
# flow from the flow_source group). Training-free: `python eval.py model=dbscan dataset=...`.
# training-free: train.py refuses it, eval.py runs it
trainable: false

module:
  _target_: multibody.baselines.ClusteringModel
  baseline:
    _target_: multibody.baselines.DBSCANBaseline
    eps: 20.0
    min_samples: 5
    flow_weight: 3.0
    # length parameters are in multiples of unit (the flow threshold: 1 cm SAPIEN/OGC-DR)
    unit: ${dataset.scale.flow_threshold}
    # larger clouds are clustered on a seeded random subset, the rest by nearest neighbour
    max_points: 1024
    seed: ${seed}
  flow_source: ${flow_source}
  num_slots: ${dataset.scale.num_slots}
  flow_threshold: ${dataset.scale.flow_threshold}
  ignore_npoint_thresh: ${dataset.scale.ignore_npoint_thresh}
  seg_metric_options: ${metrics}
  mask_postprocess: ${postprocess}
