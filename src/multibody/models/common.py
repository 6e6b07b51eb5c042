"""Pieces shared by the backbones and heads: the backbone output type, anchors, norms."""

from __future__ import annotations

from typing import NamedTuple

import torch

from multibody.geometry.so3 import IDENTITY_INDEX, icosahedral_group


class BackboneOutput(NamedTuple):
    """What every backbone returns.

    feats: (B, N, A, D) per-point features at the input points.
    levels: one (xyz (B, P, 3), feats (B, P, A, D_l)) per resolution, finest first.
    """

    feats: torch.Tensor
    levels: list[tuple[torch.Tensor, torch.Tensor]]


def anchors_for(num_anchors: int) -> torch.Tensor:
    """The anchor rotations of an A-anchor feature: the 60-element group, or the identity alone.

    -> (A, 3, 3) float32
    """
    group = icosahedral_group()
    if num_anchors == group.shape[0]:
        return group
    if num_anchors == 1:
        return group[IDENTITY_INDEX : IDENTITY_INDEX + 1]
    raise ValueError(f"num_anchors must be 60 (icosahedral group) or 1 (none), got {num_anchors}")


def instance_norm(x: torch.Tensor, eps: float) -> torch.Tensor:
    """InstanceNorm without affine parameters, per (batch, channel) over points and anchors.

    x: (B, P, A, C) -> (B, P, A, C). Statistics over (P, A) do not change when the anchor axis
    is permuted, so the norm keeps equivariance; biased variance as ``nn.InstanceNorm2d``.
    """
    var, mean = torch.var_mean(x, dim=(1, 2), keepdim=True, correction=0)
    return (x - mean) * torch.rsqrt(var + eps)


def rotated_centered_xyz(xyz: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """Coordinates relative to the cloud mean, seen from each anchor frame: R_a^T (x - mean x).

    xyz: (B, P, 3), anchors: (A, 3, 3) -> (B, P, A, 3). Rotating the input by an anchor G
    permutes the anchor axis exactly as equivariant features do, and translations cancel.
    """
    centered = xyz - xyz.mean(dim=1, keepdim=True)
    return torch.einsum("aji,bpj->bpai", anchors.to(xyz), centered)

