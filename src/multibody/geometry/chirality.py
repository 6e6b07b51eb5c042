"""Rotation-invariant coordinates that change sign under a reflection of the cloud.

Mirror-image twin parts (the two temples of a pair of glasses, a cabinet's two doors) have
mirror-image neighbourhoods, and a per-point head that is blind to reflections gives them one
slot. A pseudo-scalar breaks the tie: the point's coordinate along
the cross product n = a x b of two vectors a, b that the cloud itself defines (moments of its
centred points). Rotating the cloud rotates a, b and n alike, so the coordinate is invariant;
reflecting it flips n relative to the points (a cross product of two reflected vectors is the
reflected product times -1), so the coordinate changes sign. For an object that is its own
mirror image, a and b lie in the mirror plane, n is its normal and the coordinate is the
signed distance from the plane: the twins get opposite signs, whichever sign is which.

The axes degenerate where the moment vectors are (near) parallel or zero, as for an object
with two mirror planes: there the cross product is set by sampling noise, so an axis whose
sine between its two vectors is under ``min_sine`` gives zeros instead (the feature is then
discontinuous in the cloud, one reason it is opt in).
"""

from __future__ import annotations

import torch


def handedness_coordinates(
    points: torch.Tensor, min_sine: float = 1e-3, eps: float = 1e-12
) -> torch.Tensor:
    """Signed coordinates (B, N, 2) of each point along two moment cross products.

    points: (B, N, 3). With q = (p - mean p) / rms radius, m3 = mean |q|^2 q,
    m5 = mean |q|^4 q and C = mean q q^T, the axes are n1 = m3 x C m3 and n2 = m3 x m5,
    each normalised; an axis whose two vectors are closer to parallel than ``min_sine`` (no
    handedness that the moments show, as for a centrally symmetric cloud) gives zeros.
    Invariant to rotations and translations, odd under reflections, in units of the rms
    radius; computed in float64 outside autocast and returned in the input's dtype.
    """
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(
            f"handedness_coordinates: need points (B, N, 3), got {tuple(points.shape)}"
        )
    with torch.autocast(points.device.type, enabled=False):
        centred = points.double() - points.double().mean(dim=1, keepdim=True)
        sq = centred.pow(2).sum(dim=-1, keepdim=True)  # (B, N, 1)
        mean_sq = sq.mean(dim=1, keepdim=True).clamp_min(eps**2)
        q, sq = centred / mean_sq.sqrt(), sq / mean_sq  # |q|^2 from |p - mean|^2
        m3 = (sq * q).mean(dim=1)  # (B, 3)
        m5 = (sq.pow(2) * q).mean(dim=1)
        cm3 = (q.transpose(1, 2) @ (q @ m3.unsqueeze(-1))).squeeze(-1) / q.shape[1]  # C m3
        pairs = [(m3, cm3), (m3, m5)]
        axes = torch.stack([torch.linalg.cross(a, b) for a, b in pairs], dim=-1)  # (B, 3, 2)
        scale = torch.stack([a.norm(dim=-1) * b.norm(dim=-1) for a, b in pairs], dim=-1)
        norm = axes.norm(dim=1, keepdim=True)  # (B, 1, 2)
        keep = norm > min_sine * scale.unsqueeze(1) + eps
        axes = torch.where(keep, axes / norm.clamp_min(eps), torch.zeros_like(axes))
        return (q @ axes).to(points.dtype)
