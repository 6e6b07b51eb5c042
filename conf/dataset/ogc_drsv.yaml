# OGC-DRSV (single-view OGC-DR) in the same layout as OGC-DR (data/README.md).
datamodule:
  _target_: multibody.data.ogc.OGCDRDataModule
  root: ${paths.data_dir}/ogc_drsv
  flow_method: flowstep3d
  num_points: ${dataset.scale.num_points}
  # training pairs (null: OGC's (0,1), (1,2), (2,3), which validation keeps). Both directions:
  # OGC's loader returns both flows of a pair and its loss trains frame 2 on the reverse
  # flow; here frame 2 gets that term from the reverse pair (twice the pairs per epoch)
  train_view_pairs: [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
  # pairs on which flow and motion are scored at test: OGC's six adjacent pairs (its
  # test_flow.py flow evaluation); segmentation keeps its pairs
  test_motion_pairs: [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
  # OGC's decentralize setting for this dataset (mean of both frames subtracted)
  decentralize: false
  batch_size: 8
  eval_batch_size: 8
  num_workers: 0
  # a frame with fewer distinct parts is a data error (docs/reliability.md); 1 here: one
  # depth camera may see a single object of a room, and OGC evaluates such frames
  min_parts: 1
  # pairs read at setup to catch bad files early: none | first | all
  validate: first
  seed: ${seed}
  augmentation:
    _target_: multibody.data.common.Augmentation
    rotation: none
    up_axis: ${dataset.scale.up_axis}
    jitter: 0.0

# Plain values that model, loss and metric configs read as ${dataset.scale.X}.
scale:
  num_points: 2048
  # Base EPN radius. The authors' 0.2 gives SAPIEN's 512-point objects (unit size) about 70-90
  # neighbours per ball at the first strided layer (N/2 FPS centres); single-view clouds are
  # denser on what is seen, so 0.07 gives 74 there (0.06: 57, 0.075: 84).
  radius: 0.07
  # a layer's neighbours spread over the ball's nearest neighbor_spread x neighbors points
  # (1: the nearest; models/epn.py); 4 as on the generated rooms (conf/dataset/rooms.yaml)
  neighbor_spread: 4
  num_slots: 8
  up_axis: 1
  flow_threshold: 0.01
  ignore_npoint_thresh: 0
  # OGC's config/seg/ogcdrsv/ogcdrsv_unsup.yaml smooth_loss_params
  smooth_knn: 8
  smooth_knn_radius: 0.02
  # radius that connects a slot's points in postprocess=split_components: 1.2x
  # smooth_knn_radius, as on the articulated data (not tuned on this dataset)
  component_radius: 0.024
  # slots with fewer points go to other slots in postprocess=large_slots:
  # the articulated data's 4 % of the points, untuned
  min_segment_points: 80
  smooth_knn_weight: 3.0
  smooth_ball: 16
  smooth_ball_radius: 0.04
  smooth_ball_weight: 1.0
