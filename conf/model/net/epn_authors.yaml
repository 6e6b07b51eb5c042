# The authors' EPN stack (docs/design.md, Backbone: widths, strides, radii, neighbours, the 24-point
# kpsphere kernel), for reference and cost comparison only: ~0.86M backbone parameters and
# ~22 GFLOP per 512-point frame, far over the paper's budget. Still different from the
# release: nearest-first ball query, no FPS origin skip, our heads.
_target_: multibody.models.MultibodyNet
# the motion losses train the motion head only (see MultibodyNet)
detach_motion_inputs: true
backbone:
  _target_: multibody.models.EPNBackbone
  radius: ${dataset.scale.radius}
  neighbor_spread: ${dataset.scale.neighbor_spread}
  layers:
    - {channels: 32, stride: 2, radius: 1.0, neighbors: 96}
    - {channels: 32, stride: 1, radius: 1.41421, neighbors: 48}
    - {channels: 64, stride: 1, radius: 1.41421, neighbors: 48}
    - {channels: 64, stride: 2, radius: 2.0, neighbors: 96}
    - {channels: 64, stride: 1, radius: 2.0, neighbors: 48}
    - {channels: 128, stride: 1, radius: 2.0, neighbors: 48}
  num_anchors: 60
  kernel_layout: epn24
  kernel_ratio: 0.7
  sigma_ratio: 0.5
  intra_kernel: 12
  negative_slope: 0.01
  norm_eps: 1.0e-5
  feature_levels: [0, 1]
seg_head:
  _target_: multibody.models.InvariantSegHead
  level_dims: [64, 128]
  num_slots: ${dataset.scale.num_slots}
  num_anchors: 60
  invariance: point
  embed_dim: 128
  decoder_layers: 2
  num_heads: 4
  ffn_dim: 256
  dropout: 0.0
  temperature: 0.05
  norm_eps: 1.0e-5
  # append each point's position in an invariant cloud-level canonical frame to its features;
  # off: it lets the head memorise the part layout of the training categories (supervised
  # demo, unseen test categories: AP 39.1 with it, 48.0 without; docs/findings.md)
  position_encoding: false
motion_head:
  _target_: multibody.models.EquivariantMotionHead
  feat_dim: 192
  num_anchors: 60
  # width of the part features (the masked max pool of a linear layer over each point's
  # feature and its position relative to the part centre in the anchor's frame)
  proj_dim: 128
  # width of the anchor-pair MLP (score and residual rotation of each of the A x A pairs)
  hidden_dim: 32
  # initial temperature of the pairs' feature correlation, learned
  init_temperature: 0.1
  eps: 1.0e-6
