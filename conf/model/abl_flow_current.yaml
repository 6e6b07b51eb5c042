# Table 1 row 4: current flow estimate only (alpha = 0), no consensus.
defaults:
  - ours_unsup
  - override net: epn
  - _self_

alpha: 0.0
tau: null
