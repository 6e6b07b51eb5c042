# Table 1 row 3: + point-level invariance, past flow only, no consensus.
defaults:
  - ours_unsup
  - override net: epn
  - _self_

alpha: 1.0
tau: null
