"""Per-part rigid motion errors against the ground-truth part motions.

Not part of OGC's protocol (OGC scores flow only, :mod:`multibody.metrics.flow`); the
definitions are ours:

- GT motion of each GT part: weighted Kabsch on ``(pc1, pc1 + gt_flow)`` over the part's points
  (exact for rigid GT flow).
- Each GT part is matched to one slot by Hungarian matching on the IoU of the argmax masks (as
  for mIoU); parts left unmatched (more parts than slots) or smaller than ``min_part_points``
  (rotation undefined) are not scored.
- RotErr / RotErrMedian: mean / median over all scored parts of the dataset of the geodesic
  angle in degrees between GT and predicted rotation; TransErr: mean Euclidean distance of
  the translations (in the frame's coordinates, so it mixes in rotation error times the
  distance to the origin, as is usual for ``p' = R p + t``).

The flow that masks and motions imply is scored by :class:`SceneFlowMetrics` on
``multibody.geometry.rotations.rigid_flow``.
"""

from __future__ import annotations

import torch
from scipy.optimize import linear_sum_assignment
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import geodesic_angle
from multibody.metrics.segmentation import check_segmentation_inputs, contingency


def gt_part_motions(points: torch.Tensor, gt_flow: torch.Tensor, labels: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """GT motion of each GT part by Kabsch: points / gt_flow (B, N, 3), labels (B, N) ->
    R (B, G, 3, 3), t (B, G, 3), sizes (B, G) (labels compressed per frame, ascending)."""
    _, inverse = torch.unique(labels, return_inverse=True)
    # Compress per frame: rank of each label among the frame's own labels.
    onehot = torch.nn.functional.one_hot(inverse, int(inverse.max()) + 1)  # (B, N, U)
    present = onehot.sum(dim=1) > 0  # (B, U)
    order = torch.argsort((~present).to(torch.int8), dim=1, stable=True)
    order = order[:, : int(present.sum(dim=1).max())]  # G = most parts in a frame
    weights = onehot.gather(2, order.unsqueeze(1).expand(-1, onehot.shape[1], -1))
    weights = weights.transpose(1, 2).double()
    rot, trans = weighted_kabsch(points.double(), (points + gt_flow).double(), weights)
    return rot, trans, weights.sum(dim=2)


def match_parts_to_slots(masks: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Slot matched to each GT part (B, G) int64 by Hungarian on argmax-mask IoU; -1 = none."""
    inter, _ = contingency(masks, labels)
    inter = inter.double()
    gt_sizes, pred_sizes = inter.sum(dim=2), inter.sum(dim=1)
    iou = (inter / (gt_sizes.unsqueeze(2) + pred_sizes.unsqueeze(1) - inter).clamp_min(1)).cpu()
    match = torch.full(gt_sizes.shape, -1, dtype=torch.long)
    for f in range(iou.shape[0]):  # Hungarian is per frame by nature
        rows = torch.nonzero(gt_sizes[f] > 0).squeeze(1).cpu()
        r, c = linear_sum_assignment(iou[f, rows].numpy(), maximize=True)
        match[f, rows[r]] = torch.as_tensor(c, dtype=torch.long)
    return match.to(masks.device)


class MotionMetrics(Metric):
    """Mean and median per-part rotation error (degrees) and mean translation error.

    ``update(masks (B, N, S), rot (B, S, 3, 3), trans (B, S, 3), pc1 (B, N, 3),
    gt_flow (B, N, 3), gt_labels (B, N))``; ``compute() -> {RotErr, RotErrMedian, TransErr}``.
    """

    full_state_update = False
    is_differentiable = False
    higher_is_better = False

    def __init__(self, min_part_points: int = 3, **kwargs) -> None:
        super().__init__(**kwargs)
        if min_part_points < 1:
            raise ValueError(f"min_part_points must be >= 1, got {min_part_points}")
        self.min_part_points = int(min_part_points)
        # per scored part, for the median; a few numbers per frame
        self.add_state("rot_errs", default=[], dist_reduce_fx="cat")
        self.add_state("trans_err_sum", default=torch.tensor(0.0, dtype=torch.float64),
                       dist_reduce_fx="sum")
        self.add_state("frames", default=torch.tensor(0), dist_reduce_fx="sum")

    def update(self, masks: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor,
               pc1: torch.Tensor, gt_flow: torch.Tensor, gt_labels: torch.Tensor) -> None:
        check_segmentation_inputs(masks, gt_labels)
        b, n, s = masks.shape
        if rot.shape != (b, s, 3, 3) or trans.shape != (b, s, 3):
            raise ValueError(
                f"rot / trans must be ({b}, {s}, 3, 3) / ({b}, {s}, 3) to match masks, "
                f"got {tuple(rot.shape)} / {tuple(trans.shape)}"
            )
        if pc1.shape != (b, n, 3) or gt_flow.shape != (b, n, 3):
            raise ValueError(
                f"pc1 / gt_flow must be ({b}, {n}, 3), got {tuple(pc1.shape)} / "
                f"{tuple(gt_flow.shape)}"
            )
        masks, rot, trans = masks.detach().double(), rot.detach().double(), trans.detach().double()
        pc1, gt_flow = pc1.detach().double(), gt_flow.detach().double()
        gt_rot, gt_trans, sizes = gt_part_motions(pc1, gt_flow, gt_labels)
        match = match_parts_to_slots(masks, gt_labels)
        scored = (match >= 0) & (sizes >= self.min_part_points)
        slot = match.clamp_min(0)
        pred_rot = rot.gather(1, slot[..., None, None].expand(-1, -1, 3, 3))
        pred_trans = trans.gather(1, slot[..., None].expand(-1, -1, 3))
        rot_err = torch.rad2deg(geodesic_angle(gt_rot, pred_rot))
        trans_err = torch.linalg.vector_norm(gt_trans - pred_trans, dim=-1)
        self.rot_errs.append(rot_err[scored])
        self.trans_err_sum += trans_err[scored].sum()
        self.frames += b

    def compute(self) -> dict[str, float]:
        if int(self.frames) == 0:
            raise ValueError("MotionMetrics.compute() called before any update()")
        errs = dim_zero_cat(self.rot_errs) if len(self.rot_errs) else torch.zeros(0)
        if not len(errs):
            return {"RotErr": float("nan"), "RotErrMedian": float("nan"), "TransErr": float("nan")}
        return {
            "RotErr": float(errs.mean()),
            # the lower of the two middle values for an even count, as torch.median
            "RotErrMedian": float(errs.median()),
            "TransErr": float(self.trans_err_sum) / len(errs),
        }
