# The demo's articulated data with four more training categories (folding_knife, stapler,
# desk_fan, bucket: thin hinged parts and parts spinning in place, as the unseen val/test
# categories have). Val and test categories are the default ones, so test AP stays on
# categories never seen in training. Same 120 scenes and split sizes, and the same val and
# test objects (scene ids and streams are the demo's): only the training objects differ.
defaults:
  - articulated

datamodule:
  root: ${paths.data_dir}/articulated_wide
  generate:
    split_categories:
      train: [cabinet_drawers, cabinet_doors, laptop, lamp, faucet, box_with_lid, oven,
              robot_arm, folding_knife, stapler, desk_fan, bucket]
      val: [refrigerator, scissors]
      test: [microwave, eyeglasses]
