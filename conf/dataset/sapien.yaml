# SAPIEN articulated objects in the MultiBodySync release layout (data/README.md):
# <root>/<subset>/{meta.json,data/%06d.npz,flow_preds/}. The protocol of OGC and the authors
# (their train_seg.py / test_seg.py): train and validate on the ShapeNet-part release
# mbs-shapepart, test on mbs-sapien.
datamodule:
  _target_: multibody.data.sapien.SapienDataModule
  root: ${paths.data_dir}/sapien
  # train and val splits
  subset: mbs-shapepart
  # test split (null: the same subset)
  test_subset: mbs-sapien
  flow_method: flowstep3d
  # training pairs (null: the split's default (0,1), (1,2), (2,3)). Both directions, as OGC's
  # flow_preds hold them: frame 2 of each pair gets the reverse pair's flow and so its own
  # dynamic-loss term, as in OGC's trainer (twice the pairs per epoch)
  train_view_pairs: [[0, 1], [1, 0], [1, 2], [2, 1], [2, 3], [3, 2]]
  num_points: ${dataset.scale.num_points}
  # pairs on which flow and motion are scored at test: all ordered pairs of the 4 frames, as
  # MultiBodySync and the paper's authors (eq_test_2head_oa_icp.py); segmentation keeps its pairs
  test_motion_pairs: [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3], [1, 0], [2, 0], [3, 0], [2, 1], [3, 1], [3, 2]]
  batch_size: 8
  eval_batch_size: 8
  num_workers: 0
  # a frame with fewer distinct parts is a data error (docs/reliability.md); 1 here: the
  # MultiBodySync clouds are single-camera scans, which may see one part of an object only
  # (a closed drawer), and OGC and the authors evaluate such frames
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
  num_points: 512
  radius: 0.2
  # a layer's neighbours spread over the ball's nearest neighbor_spread x neighbors points
  # (1: the nearest; models/epn.py)
  neighbor_spread: 1
  # RMS distance of a frame's points from their centroid; the Python API scales a user's pair
  # to it (multibody.resampling). Measured on the generated articulated train split: 0.307 for
  # complete clouds, 0.303 for depth scans (objects of bounding-box diagonal 1)
  rms_radius: 0.3
  num_slots: 8
  # y is up in the camera frames (OGC augments SAPIEN about y; our generators use y-up cameras)
  up_axis: 1
  flow_threshold: 0.01
  ignore_npoint_thresh: 0
  smooth_knn: 8
  smooth_knn_radius: 0.1
  # radius that connects a slot's points in postprocess=split_components (docs/findings.md,
  # Evaluation: chosen on the generated articulated data's val split)
  component_radius: 0.12
  # slots with fewer points go to other slots in postprocess=large_slots:
  # as on the generated articulated data (same point count), untuned
  min_segment_points: 20
  smooth_knn_weight: 3.0
  smooth_ball: 16
  smooth_ball_radius: 0.2
  smooth_ball_weight: 1.0
