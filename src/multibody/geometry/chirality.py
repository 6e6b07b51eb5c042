"""Rotation-invariant coordinates that change sign under a reflection of the cloud.

Mirror-image twin parts (the two temples of a pair of glasses, a cabinet's two doors) have
mirror-image neighbourhoods, and a per-point head that is (in practice) also blind to
reflections gives them one slot. A pseudo-scalar breaks the tie: the point's coordinate along
the cross product n = a x b of two vectors a, b that the cloud itself defines (moments of its
centred points). Rotating the cloud rotates a, b and n alike, so the coordinate is invariant;
reflecting it flips n relative to the points (a cross product of two reflected vectors is the
reflected product times -1), so the coordinate changes sign. For an object that is its own
mirror image, a and b lie in the mirror plane, n is its normal and the coordinate is the
signed distance from the plane: the twins get opposite signs, whichever sign is which.
"""

from __future__ import annotations

import torch


def handedness_coordinates(points: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Signed coordinates (B, N, 2) of each point along two moment cross products.

    points: (B, N, 3). With q = (p - mean p) / rms radius, m3 = mean |q|^2 q,
    m5 = mean |q|^4 q and C = mean q q^T, the axes are n1 = m3 x C m3 and n2 = m3 x m5,
    each normalised; an axis shorter than ``eps`` (no handedness that the moments show, as
    for a centrally symmetric cloud) gives zeros. Invariant to rotations and translations,
    odd under reflections, in units of the rms radius.
    """
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(
            f"handedness_coordinates: need points (B, N, 3), got {tuple(points.shape)}"
        )
    centred = points - points.mean(dim=1, keepdim=True)
    sq = centred.pow(2).sum(dim=-1, keepdim=True)  # (B, N, 1)
    q = centred / sq.mean(dim=1, keepdim=True).sqrt().clamp_min(eps)
    sq = q.pow(2).sum(dim=-1, keepdim=True)
    m3 = (sq * q).mean(dim=1)  # (B, 3)
    m5 = (sq.pow(2) * q).mean(dim=1)
    cov = q.transpose(1, 2) @ q / q.shape[1]  # (B, 3, 3)
    axes = torch.stack(
        [torch.linalg.cross(m3, (cov @ m3.unsqueeze(-1)).squeeze(-1)), torch.linalg.cross(m3, m5)],
        dim=-1,
    )  # (B, 3, 2)
    norm = axes.norm(dim=1, keepdim=True)
    axes = torch.where(norm > eps, axes / norm.clamp_min(eps), torch.zeros_like(axes))
    return q @ axes
