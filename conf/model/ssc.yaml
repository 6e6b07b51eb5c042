# Classical baseline: sparse subspace clustering (SSC-OMP over each point's nearest
# neighbours) of the homogeneous motion feature, then spectral clustering (eigengap count).
# training-free: train.py refuses it, eval.py runs it
trainable: false

module:
  _target_: multibody.baselines.ClusteringModel
  baseline:
    _target_: multibody.baselines.SSCBaseline
    n_clusters: null
    max_clusters: ${dataset.scale.num_slots}
    n_neighbors: 20
    n_nonzero: 4
    flow_weight: 3.0
    affine_offset: 1.0
    ridge: 1.0e-6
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
