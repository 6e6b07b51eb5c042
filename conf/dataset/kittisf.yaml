# KITTI-SF as processed and downsampled by OGC (data/README.md):
# <root>/data/%06d/{pc1,pc2,segm1,segm2,flow1,flow2}.npy; optional <root>/splits/{train,val}.txt
# (without them OGC's lists: train 000000-000099, val 000100-000199); testing uses val.txt as
# OGC does.
datamodule:
  _target_: multibody.data.kittisf.KITTISFDataModule
  root: ${paths.data_dir}/kittisf
  flow_method: flowstep3d
  # other split lists, e.g. {train: /abs/mine.txt}: a path absolute or under <root>/splits,
  # per split (train / val / test); null: train.txt, val.txt, and val.txt for testing
  split_files: null
  num_points: ${dataset.scale.num_points}
  # training pairs (null: OGC's (0,1), which validation keeps). Both directions:
  # OGC's loader returns both flows of a pair and its loss trains frame 2 on the reverse
  # flow; here frame 2 gets that term from the reverse pair (twice the pairs per epoch)
  train_view_pairs: [[0, 1], [1, 0]]
  # OGC's decentralize setting for this dataset (mean of both frames subtracted)
  decentralize: true
  batch_size: 4
  eval_batch_size: 4
  num_workers: 0
  # a street scene may hold only static background: one part is a valid frame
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
  num_points: 8192
  # Base EPN radius. The authors' 0.2 gives SAPIEN's 512-point objects (unit size) about 70-90
  # neighbours per ball at the first strided layer (N/2 FPS centres); 1.0 m gives 77 on the
  # generated 8192-point street scans (0.5 m: 22, 1.5 m: 160). Mean point spacing: 0.13 m.
  radius: 1.0
  # a layer's neighbours spread over the ball's nearest neighbor_spread x neighbors points
  # (1: the nearest; models/epn.py)
  neighbor_spread: 1
  num_slots: 10
  up_axis: 1
  flow_threshold: 0.05
  # OGC ignores objects under 50 points in KITTI-SF evaluation
  ignore_npoint_thresh: 50
  # OGC's config/seg/kittisf/kittisf_unsup.yaml smooth_loss_params
  smooth_knn: 32
  smooth_knn_radius: 1.0
  # radius that connects a slot's points in postprocess=split_components: 1.2x
  # smooth_knn_radius, as on the articulated data (not tuned on this dataset)
  component_radius: 1.2
  # slots with fewer points go to other slots in postprocess=large_slots:
  # the size under which the protocol ignores a ground-truth object, untuned
  min_segment_points: 50
  smooth_knn_weight: 3.0
  smooth_ball: 64
  smooth_ball_radius: 2.0
  smooth_ball_weight: 1.0
