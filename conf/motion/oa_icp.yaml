# OGC's object-aware ICP as OGC runs it (oa_icp.py of vLAR-group/OGC): frame 2's slots matched
# to frame 1's, then ICP among the frame-2 points of each part, from the cold-start flow.
defaults:
  - icp
  - _self_

method: oa_icp
reassign: false
