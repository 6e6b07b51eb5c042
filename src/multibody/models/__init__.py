"""Networks: the EPN backbone, the invariant segmentation and equivariant motion heads."""

from multibody.models.common import BackboneOutput
from multibody.models.epn import EPNBackbone, PointConvBackbone
from multibody.models.motion_head import EquivariantMotionHead
from multibody.models.net import MultibodyNet
from multibody.models.postprocess import restrict_to_large_slots, source_slots
from multibody.models.seg_head import InvariantSegHead

__all__ = [
    "BackboneOutput",
    "EPNBackbone",
    "EquivariantMotionHead",
    "InvariantSegHead",
    "MultibodyNet",
    "PointConvBackbone",
    "restrict_to_large_slots",
    "source_slots",
]
