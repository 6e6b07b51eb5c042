# Supervised variant (Ours-sup): masks from ground-truth instances, motions from GT transforms.
# It has no flow memory, so the strategy callbacks do nothing for it.
defaults:
  - ours_unsup
  - override loss: supervised
  - _self_
