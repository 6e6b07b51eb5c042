# Table 1 row 2: SE(3) features with one global anchor selection, past flow only, no consensus.
defaults:
  - ours_unsup
  - override net: epn_global
  - _self_

alpha: 1.0
tau: null
