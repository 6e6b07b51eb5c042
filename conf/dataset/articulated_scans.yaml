# The generated articulated objects as one depth camera sees them (multibody.data.articulated,
# view=scan): single-view partial scans with depth noise and returns lost at grazing angles,
# like MultiBodySync's SAPIEN clouds, with the four extra training categories of
# dataset=articulated_wide. Val and test keep the default unseen categories. The pretrained
# model (experiment=pretrained) trains on it.
defaults:
  - articulated_wide

datamodule:
  root: ${paths.data_dir}/articulated_scans
  generate:
    view: scan
