"""Clean-ups of a network's soft slot masks before they are scored (conf/postprocess)."""

from __future__ import annotations

import torch

from multibody.geometry.sampling import nearest_allowed


def restrict_to_large_slots(
    points: torch.Tensor, masks: torch.Tensor, min_points: int
) -> torch.Tensor:
    """Soft masks restricted to the slots whose hard segment has ``min_points`` points or more.

    Every point's probabilities are renormalised over those slots. The points of a smaller
    slot (a sliver of a few boundary points, which the protocol would score as a false
    positive part) thereby go to their most probable large slot, and every segment's
    confidence (its mean probability) no longer counts the mass that its points put on slots
    that are no segment at all (empty or tiny ones); the AP gain needs the latter
    (docs/findings.md, session 10). A point that no large slot gives any probability (hard
    masks, as the clustering baselines') takes the row of its nearest point in a large slot.
    The largest slot of a cloud always counts as large.

    points: (B, N, 3), masks: (B, N, S) float -> (B, N, S).
    """
    if masks.ndim != 3 or masks.shape[:2] != points.shape[:2]:
        raise ValueError(f"restrict_to_large_slots: masks must be (B, N, S) over the points "
                         f"{tuple(points.shape)}, got {tuple(masks.shape)}")  # fmt: skip
    if min_points < 1:
        raise ValueError(f"restrict_to_large_slots: min_points must be >= 1, got {min_points}")
    labels = masks.argmax(dim=-1)  # (B, N)
    counts = torch.zeros(masks.shape[0], masks.shape[-1], dtype=torch.long, device=masks.device)
    counts.scatter_add_(1, labels, torch.ones_like(labels))  # (B, S) hard segment sizes
    large = (counts >= min_points) | (counts == counts.amax(dim=1, keepdim=True))
    kept = masks * large.unsqueeze(1).to(masks.dtype)
    total = kept.sum(dim=-1, keepdim=True)
    out = kept / total.clamp_min(torch.finfo(masks.dtype).tiny)
    orphan = total.squeeze(-1) == 0  # (B, N)
    if orphan.any():
        nearest = nearest_allowed(points, large.gather(1, labels), query=orphan)
        nearest = nearest.unsqueeze(-1).expand_as(out)  # (B, N, S)
        out = torch.where(orphan.unsqueeze(-1), out.gather(1, nearest), out)
    return out
