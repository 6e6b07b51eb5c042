# Table 1 row 5: past + current flow (alpha = 0.9), no consensus. Row 6 is ours_unsup.
defaults:
  - ours_unsup
  - override net: epn
  - _self_

alpha: 0.9
tau: null
