"""Clean-ups of a network's soft slot masks before they are scored (conf/postprocess)."""

from __future__ import annotations

import torch

from multibody.geometry.sampling import pairwise_sq_dist


def absorb_small_slots(points: torch.Tensor, masks: torch.Tensor, min_points: int) -> torch.Tensor:
    """Soft masks without the slots whose hard segment has fewer than ``min_points`` points.

    The protocol scores every non-empty slot as a predicted part, so a slot that wins a few
    stray points (a boundary sliver) is a false positive at the confidence of its few most
    certain points. Such a slot's column is zeroed and every point's probabilities are
    renormalised over the remaining slots, so its points go to their most probable other slot;
    a point that no remaining slot gives any probability (hard masks, as the clustering
    baselines') takes the row of its nearest point in a remaining slot instead. The largest
    slot of a cloud always stays.

    points: (B, N, 3), masks: (B, N, S) -> (B, N, S).
    """
    if masks.ndim != 3 or masks.shape[:2] != points.shape[:2]:
        raise ValueError(f"absorb_small_slots: masks must be (B, N, S) over the points "
                         f"{tuple(points.shape)}, got {tuple(masks.shape)}")  # fmt: skip
    if min_points < 1:
        raise ValueError(f"absorb_small_slots: min_points must be >= 1, got {min_points}")
    counts = torch.zeros(masks.shape[0], masks.shape[-1], dtype=torch.long, device=masks.device)
    labels = masks.argmax(dim=-1)
    counts.scatter_add_(1, labels, torch.ones_like(labels))  # (B, S) hard segment sizes
    keep = (counts >= min_points) | (counts == counts.amax(dim=1, keepdim=True))
    kept = masks * keep.unsqueeze(1).to(masks.dtype)
    total = kept.sum(dim=-1, keepdim=True)
    out = kept / total.clamp_min(torch.finfo(masks.dtype).tiny)
    orphan = total.squeeze(-1) == 0  # (B, N)
    if orphan.any():
        in_kept = keep.gather(1, labels) & ~orphan  # (B, N) points that stay where they are
        dist = pairwise_sq_dist(points, points).masked_fill(~in_kept.unsqueeze(1), float("inf"))
        nearest = dist.argmin(dim=-1, keepdim=True).expand_as(out)  # (B, N, S)
        out = torch.where(orphan.unsqueeze(-1), out.gather(1, nearest), out)
    return out
