# Per-part motions from the robust weighted Kabsch of the cold-start flow and the reassignment
# alone: no correspondence search in frame 2 (the cheapest estimator).
defaults:
  - icp
  - _self_

method: kabsch
