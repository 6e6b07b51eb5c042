"""Pieces shared by the backbones and heads: the backbone output type, anchors, norms."""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch.autograd.function import once_differentiable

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


def _norm_stats(x: torch.Tensor, eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and 1 / std over dim 1 of (B, R, C), two-pass (as exact as Welford).

    ``torch.var_mean`` over a non-innermost axis is ~20x slower on CPU than a mean and a
    vector norm of the centred values, which give the same biased variance.
    """
    mean = x.mean(dim=1, keepdim=True)
    sq = torch.linalg.vector_norm(x - mean, dim=1, keepdim=True).square()
    return mean, torch.rsqrt(sq / x.shape[1] + eps)


def instance_norm(x: torch.Tensor, eps: float) -> torch.Tensor:
    """InstanceNorm without affine parameters, per (batch, channel) over points and anchors.

    x: (B, P, A, C) -> (B, P, A, C). Statistics over (P, A) do not change when the anchor axis
    is permuted, so the norm keeps equivariance; biased variance as ``nn.InstanceNorm2d``.
    """
    flat = x.reshape(x.shape[0], -1, x.shape[-1])
    mean, rstd = _norm_stats(flat, eps)
    return ((flat - mean) * rstd).view_as(x)


class _NormLeakyReLU(torch.autograd.Function):
    """leaky_relu(instance_norm(x)) over dim 1 of (B, R, C), with a hand-written backward.

    Backward of y = (x - mean) * rstd: dx = rstd * (dy - mean(dy) - y * mean(dy * y)), two
    fused passes instead of autograd's chain through the reductions.
    """

    @staticmethod
    def forward(ctx, x, eps, slope):  # noqa: ANN001, ANN205
        mean, rstd = _norm_stats(x, eps)
        y = (x - mean).mul_(rstd)
        ctx.save_for_backward(y, rstd)
        ctx.slope = slope
        return F.leaky_relu(y, slope)

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # noqa: ANN001, ANN205
        y, rstd = ctx.saved_tensors
        dy = torch.ops.aten.leaky_relu_backward(grad, y, ctx.slope, False)
        r = y.shape[1]
        m1 = dy.sum(dim=1, keepdim=True) / r
        m2 = torch.linalg.vecdot(dy, y, dim=1).unsqueeze(1) / r
        return torch.addcmul(torch.addcmul(-rstd * m1, y, -rstd * m2), dy, rstd), None, None


def instance_norm_leaky_relu(x: torch.Tensor, eps: float, slope: float) -> torch.Tensor:
    """``leaky_relu(instance_norm(x, eps), slope)`` in one autograd node.

    x: (B, P, A, C) -> (B, P, A, C); equal to the composition to rounding (tested).
    """
    flat = x.reshape(x.shape[0], -1, x.shape[-1])
    return _NormLeakyReLU.apply(flat, eps, slope).view_as(x)


def rotated_centered_xyz(xyz: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """Coordinates relative to the cloud mean, seen from each anchor frame: R_a^T (x - mean x).

    xyz: (B, P, 3), anchors: (A, 3, 3) -> (B, P, A, 3). Rotating the input by an anchor G
    permutes the anchor axis exactly as equivariant features do, and translations cancel.
    """
    centered = xyz - xyz.mean(dim=1, keepdim=True)
    return torch.einsum("aji,bpj->bpai", anchors.to(xyz), centered)

