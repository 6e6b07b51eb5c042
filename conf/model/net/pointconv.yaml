# Ablation (Table 1 row 1, "no SE(3) features"): KPConv-style backbone without anchors
# (A = 1, kernel not rotated, centred coordinates as input features) and the same heads; the
# motion head has one anchor pair, whose residual is the rotation. Wider than the EPN, which
# pays for 60 anchors.
_target_: multibody.models.MultibodyNet
# the motion losses train the motion head only (see MultibodyNet)
detach_motion_inputs: true
backbone:
  _target_: multibody.models.PointConvBackbone
  radius: ${dataset.scale.radius}
  neighbor_spread: ${dataset.scale.neighbor_spread}
  # radius is in units of the base radius; x sqrt(2) per halving keeps the expected
  # neighbour count on a surface constant
  layers:
    - {channels: 24, stride: 2, radius: 1.0, neighbors: 24}
    - {channels: 48, stride: 2, radius: 1.41421, neighbors: 24}
    - {channels: 96, stride: 2, radius: 2.0, neighbors: 24}
  kernel_layout: ico13
  kernel_ratio: 0.7
  sigma_ratio: 0.5
  input_xyz: true
  negative_slope: 0.01
  norm_eps: 1.0e-5
  feature_levels: [-1]
seg_head:
  _target_: multibody.models.InvariantSegHead
  level_dims: [24, 48, 96]
  num_slots: ${dataset.scale.num_slots}
  num_anchors: 1
  invariance: point
  embed_dim: 64
  decoder_layers: 2
  num_heads: 4
  ffn_dim: 128
  dropout: 0.0
  temperature: 0.05
  norm_eps: 1.0e-5
  # append each point's position in an invariant cloud-level canonical frame to its features;
  # off: it lets the head memorise the part layout of the training categories (supervised
  # demo, unseen test categories: AP 39.1 with it, 48.0 without; docs/findings.md)
  position_encoding: false
motion_head:
  _target_: multibody.models.EquivariantMotionHead
  feat_dim: 96
  num_anchors: 1
  # width of the part features (the masked max pool of a linear layer over each point's
  # feature and its position relative to the part centre in the anchor's frame)
  proj_dim: 16
  # width of the anchor-pair MLP (score and residual rotation of each of the A x A pairs)
  hidden_dim: 32
  # initial temperature of the pairs' feature correlation, learned
  init_temperature: 0.1
  eps: 1.0e-6
