# Table 1 row 1: no SE(3) features (non-equivariant backbone), cold-start flow kept (past only), no consensus.
defaults:
  - ours_unsup
  - override net: pointconv
  - _self_

alpha: 1.0
tau: null
