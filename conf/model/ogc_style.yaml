# OGC-style baseline of Table 2: non-equivariant backbone, fixed cold-start flow, no consensus
# (the same recipe as ablation row 1).
defaults:
  - abl_no_se3
  - _self_
