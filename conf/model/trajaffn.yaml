# Classical baseline: Gaussian affinity of flow (trajectory) and position on a kNN graph, then
# spectral clustering (eigengap count).
# training-free: train.py refuses it, eval.py runs it
trainable: false

module:
  _target_: multibody.baselines.ClusteringModel
  baseline:
    _target_: multibody.baselines.TrajAffnBaseline
    n_clusters: null
    max_clusters: ${dataset.scale.num_slots}
    n_neighbors: 16
    flow_sigma: 2.0
    space_sigma: 10.0
    # floor of the relative eigengap that picks the cluster count
    gap_floor: 1.0e-2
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
