"""Part motion estimation: per-part rigid motions and the refined flow of a segmented pair."""

from multibody.motion.estimator import PartMotionEstimator
from multibody.motion.fitting import robust_kabsch
from multibody.motion.icp import object_aware_icp, part_correspondences
from multibody.motion.matching import align_slots, carry_masks, match_slots, permute_slots

__all__ = [
    "PartMotionEstimator",
    "align_slots",
    "carry_masks",
    "match_slots",
    "object_aware_icp",
    "part_correspondences",
    "permute_slots",
    "robust_kabsch",
]
