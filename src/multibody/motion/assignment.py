"""Which part motion moves each point: the one that best explains its neighbourhood's flow.

A predicted segmentation is wrong near part boundaries and wherever two parts share a slot;
moving such points with their slot's motion sends them where that slot goes, far from where
they go. Each slot's motion is fitted robustly, so it is the motion of the slot's majority;
each point then takes the slot motion that predicts its cold-start flow best. A point whose
own flow no slot motion predicts within ``fallback_residual`` (a gross flow error, or a part
that no slot holds) is scored by the median residual over its ``neighbours`` nearest points
instead, so that it follows its neighbourhood; where even that exceeds
``fallback_residual``, no slot moves the point as it moves and it keeps its cold-start
flow. Scoring every point by its neighbourhood alone would move the points at a part
boundary, whose neighbourhood is half another part, with the other part.
"""

from __future__ import annotations

import torch

from multibody.geometry.rotations import part_residuals
from multibody.geometry.sampling import gather_points, knn


def assign_motions(
    points: torch.Tensor,
    flow: torch.Tensor,
    rot: torch.Tensor,
    trans: torch.Tensor,
    neighbours: int = 8,
    fallback_residual: float = 0.1,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The slot motion that moves each point (module docstring).

    points, flow (B, N, 3); rot (B, S, 3, 3), trans (B, S, 3) -> one-hot masks (B, N, S) of
    the chosen slot, and ``keep`` (B, N) bool: False where no slot explains the point's
    neighbourhood within ``fallback_residual`` (scene units).
    """
    if neighbours < 1 or not fallback_residual > 0:
        raise ValueError(f"assign_motions: need neighbours >= 1 and fallback_residual > 0, got "
                         f"{neighbours}, {fallback_residual}")
    residuals = part_residuals(points, points + flow, rot, trans).transpose(1, 2)  # (B, N, S)
    _, idx = knn(points, points, min(neighbours, points.shape[1]))
    local = gather_points(residuals, idx).median(dim=2).values  # (B, N, S)
    own_best, own_slot = residuals.min(dim=-1)
    local_best, local_slot = local.min(dim=-1)
    explained = own_best <= fallback_residual
    best = torch.where(explained, own_best, local_best)
    slot = torch.where(explained, own_slot, local_slot)
    masks = torch.nn.functional.one_hot(slot, rot.shape[1]).to(points.dtype)
    return masks, best <= fallback_residual
