"""Rigid motion of each part from a scene flow: robust (iteratively reweighted) Kabsch.

A cold-start flow has gross outliers and, where a predicted part straddles two true parts,
points that move with another part. A plain weighted Kabsch lets both pull the fit. Here each
point's weight is its mask probability times a Cauchy weight of its residual under the
current fit, ``1 / (1 + (r / c)^2)``, and the fit is repeated: points that the part's motion
does not explain lose their say. The scale ``c`` starts at the part's median residual under
the plain fit (mask-weighted), so that half of the part keeps a strong say however wrong
that fit is, and shrinks with the median as the fit locks onto the part's majority, down to
``scale``.
"""

from __future__ import annotations

import torch

from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import part_residuals


def cauchy_weights(residuals: torch.Tensor, scale: float | torch.Tensor) -> torch.Tensor:
    """``1 / (1 + (r / scale)^2)`` of residuals (any shape; ``scale`` broadcasts), in (0, 1]."""
    return 1.0 / (1.0 + (residuals / scale).square())


def weighted_median(values: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The weighted median along the last axis (the smallest value with at least half the
    weight at or below it). values, weights: (..., N), weights >= 0 -> (...)."""
    values, order = values.sort(dim=-1)
    cumulative = weights.gather(-1, order).cumsum(dim=-1)
    below = (cumulative < 0.5 * cumulative[..., -1:]).sum(dim=-1, keepdim=True)
    return values.gather(-1, below.clamp(max=values.shape[-1] - 1))[..., 0]


def robust_kabsch(
    points: torch.Tensor,
    target: torch.Tensor,
    masks: torch.Tensor,
    iters: int = 5,
    scale: float = 0.02,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per part ``s`` the motion ``(R_s, t_s)`` that maps ``points`` onto ``target``, fitted
    by Kabsch with weights ``masks[..., s]`` times Cauchy weights of the residuals.

    points, target: (B, N, 3); masks: (B, N, S) soft or hard -> R (B, S, 3, 3), t (B, S, 3).
    ``iters`` = 0 is the plain weighted Kabsch; ``scale`` (scene units) is the smallest
    residual at which a point's weight halves. Empty parts give the identity
    (:func:`weighted_kabsch`).
    """
    if iters < 0 or not scale > 0:
        raise ValueError(f"robust_kabsch: need iters >= 0 and scale > 0, got {iters}, {scale}")
    weights = masks.transpose(1, 2)  # (B, S, N)
    rot, trans = weighted_kabsch(points, target, weights)
    for _ in range(iters):
        residuals = part_residuals(points, target, rot, trans)  # (B, S, N)
        c = weighted_median(residuals, weights).clamp_min(scale)[..., None]
        rot, trans = weighted_kabsch(points, target, weights * cauchy_weights(residuals, c))
    return rot, trans
