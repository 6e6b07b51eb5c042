"""The full network: shared backbone on both frames, invariant masks, equivariant motions."""

from __future__ import annotations

import torch
from torch import nn

from multibody.models.epn import PointConvStack
from multibody.models.motion_head import EquivariantMotionHead
from multibody.models.seg_head import InvariantSegHead
from multibody.motion.matching import carry_masks, match_slots


class MultibodyNet(nn.Module):
    """``forward(pc1, pc2)`` -> dict of ``docs/contracts.md``.

    pc1, pc2: (B, N, 3) -> masks1, masks2 (B, N, S); rot (B, S, 3, 3), trans (B, S, 3) part
    motions frame 1 -> frame 2 of frame 1's slots; rot_logits (B, S, A), rot_candidates
    (B, S, A, 3, 3); slots2 (B, S) the frame-2 slot whose part the head moved slot s onto;
    feats1, feats2 (B, N, A, D). The backbone runs once on both frames stacked along the
    batch axis.

    ``flow`` (B, N, 3), optional, a scene flow of pc1: the two frames' slots are then matched
    through it (frame 1's masks carried along it, Hungarian on IoU:
    :mod:`multibody.motion.matching`) before the motion head pools them; without it slot s
    is the same part in both frames.

    ``detach_motion_inputs``: the motion head sees the backbone features and the masks as
    constants, so the motion losses train the motion head alone. On by default, because the
    head's gradient hurt the segmentation where it was measured: on the tiny unsupervised
    run of ``tests/test_pipeline.py`` (24 scenes, 8 epochs) with it off, test AP rose from 0
    to 0.13 only and the Rand index by 0.04, short of the test's thresholds that it passes
    on; with the earlier motion head (a softmax mean of the anchors) the rotation regression
    dominated the backbone's updates (supervised, 100 steps: train AP 0.10 against 0.71). On
    the README's main job (one seed each) it made no clear difference: test AP 55.3 off,
    53.6 on (docs/motion.md).
    """

    def __init__(
        self,
        backbone: PointConvStack,
        seg_head: InvariantSegHead,
        motion_head: EquivariantMotionHead,
        detach_motion_inputs: bool = True,
    ) -> None:
        super().__init__()
        self.detach_motion_inputs = detach_motion_inputs
        if seg_head.level_dims != backbone.level_dims:
            raise ValueError(
                f"MultibodyNet: seg_head.level_dims {seg_head.level_dims} must equal the "
                f"backbone's level widths {backbone.level_dims}"
            )
        if (motion_head.feat_dim, motion_head.num_anchors) != (
            backbone.out_dim, backbone.num_anchors
        ):
            raise ValueError(
                f"MultibodyNet: motion_head expects (D, A) = ({motion_head.feat_dim}, "
                f"{motion_head.num_anchors}), the backbone gives ({backbone.out_dim}, "
                f"{backbone.num_anchors})"
            )
        self.backbone, self.seg_head, self.motion_head = backbone, seg_head, motion_head

    def forward(
        self, pc1: torch.Tensor, pc2: torch.Tensor, flow: torch.Tensor | None = None
    ) -> dict[str, torch.Tensor]:
        if pc1.shape != pc2.shape or pc1.ndim != 3 or pc1.shape[-1] != 3:
            raise ValueError(
                f"MultibodyNet: pc1 and pc2 must both be (B, N, 3), got {tuple(pc1.shape)} "
                f"and {tuple(pc2.shape)}"
            )
        both = torch.cat([pc1, pc2], dim=0)
        out = self.backbone(both)
        masks1, masks2 = self.seg_head(both, out.levels).chunk(2, dim=0)
        feats1, feats2 = out.feats.chunk(2, dim=0)
        if flow is None:
            slots2 = torch.arange(masks1.shape[-1], device=pc1.device).expand(len(pc1), -1)
        else:
            with torch.no_grad():
                slots2 = match_slots(carry_masks(pc1, pc2, masks1, flow), masks2)
        inputs = (feats1, feats2, masks1, masks2)
        if self.detach_motion_inputs:
            inputs = tuple(x.detach() for x in inputs)
        motion = self.motion_head(pc1, pc2, *inputs, slots2)
        return {"masks1": masks1, "masks2": masks2, **motion, "slots2": slots2,
                "feats1": feats1, "feats2": feats2}
