# The paper's full unsupervised model: EPN backbone with point-level invariant segmentation
# head and part-level equivariant motion head, trained with the flow memory, the online flow
# update (alpha) and the motion-head consensus (tau).
defaults:
  - net: epn
  - loss: unsupervised
  - _self_

# weight of the OLD flow in the online update (1: past flow only, 0: current estimate only)
alpha: 0.9
# consensus temperature beta = exp(-tau ||R p + t - p'||); null disables consensus
tau: 1.0

module:
  _target_: multibody.training.MultibodyModule
  net: ${model.net}
  loss: ${model.loss}
  optimizer:
    _target_: torch.optim.Adam
    _partial_: true
    # OGC's learning rate (the paper's authors: 2e-4, which conf/study/reproduce_full.yaml
    # keeps). At CPU budgets 2e-4 underfits: generated complete rooms, ours_sup, 4 epochs,
    # test AP 49.3 against 38.3 (docs/scenes.md); articulated ours_sup 39.1 against 34.7,
    # ours_unsup level (docs/findings.md)
    lr: 1.0e-3
  scheduler:
    _target_: multibody.training.schedules.sample_step_decay
    _partial_: true
    batch_size: ${dataset.datamodule.batch_size}
    every_samples: 200000
    gamma: 0.7
    min_lr: 1.0e-5
  flow_threshold: ${dataset.scale.flow_threshold}
  ignore_npoint_thresh: ${dataset.scale.ignore_npoint_thresh}
  seg_metric_options: ${metrics}
  # what the segmentation metrics score: the slots, or a post-process of them (conf/postprocess)
  mask_postprocess: ${postprocess}
  # validation and test score the masks averaged over this many passes of each pair: the
  # unrotated one and eval_rotations - 1 rotated copies, drawn once with eval_rotation_seed
  # (1 = the network's own pass; multibody.models.ensemble). The EPN is exactly invariant only
  # under its 60 anchors (docs/findings.md, Backbone: +0.9 test AP, opt in).
  eval_rotations: 1
  eval_rotation_seed: 0
  # test-time motion: the estimator (conf/motion) over the predicted masks and the cold-start
  # flow of the run's flow source on each motion pair (dataset.datamodule.test_motion_pairs)
  motion_estimator: ${motion}
  cold_flow: ${flow_source}
