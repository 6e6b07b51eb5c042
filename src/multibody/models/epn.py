"""Equivariant point network (EPN, Chen et al. 2021) backbone on the 60 icosahedral anchors.

Features live on (points, anchors, channels): ``(B, P, A, C)``. One layer (EPN's separable
block; docs/design.md, Backbone) is

    y    = LReLU(IN(inter(x)))      point conv, kernel points rotated by each anchor
    y    = LReLU(IN(intra(y)))      group conv over a fixed set of anchor neighbours
    out  = y + LReLU(IN(W x_c))     1x1 skip on the features of the centers

with InstanceNorm over (P, A) (no affine), leaky ReLU. The inter conv weight of neighbour n,
kernel point j and anchor a is ``relu(1 - |d_n - R_a k_j|^2 / sigma)`` (padded ball-query
slots get 0); anchor a of the output only sees anchor a of the input (same anchor for
feature and kernel), which together with the right-multiplication intra table makes the
layer exactly equivariant: rotating the input by anchor g permutes the anchor axis by
``pi_g(a) = idx(R_g^T R_a)``.

Speed (EPN's dense per-anchor evaluation, made cheaper):
- Kernel weights depend only on (centers, radius), so they are computed once per level and
  shared by the stride-1 layers there.
- When the kernel point set is closed under the group (the ``ico13`` layout: origin plus
  icosahedron vertices), rotating the kernel by R_a only permutes its points:
  ``R_a k_j = k_{perm[a, j]}``. The weights then need no anchor axis, and the
  neighbour aggregation of all anchors and channels is a single matmul per center,
  ``(K, nn) @ (nn, A*C)``, followed by a per-anchor permutation of the kernel axis. The
  general path (EPN's own non-symmetric 24-point kernel) rotates the kernel explicitly.
- The linear maps are ``(B*P*A, K*C) @ (K*C, C_out)`` matmuls.
- Fused, chunked kernels (:class:`_InterConv`, :class:`_IntraConv`) for both convs: the
  12-24x blown-up gathers (neighbours, anchor neighbours) are built one chunk of centers at
  a time, multiplied and dropped instead of stored; the backward passes undo the kernel
  and anchor permutations with gathers by the inverse permutations instead of autograd's
  accumulating ``index_put_`` (only the irregular neighbour gather is scatter-added). Same
  matmuls (and FLOPs) as the plain autograd composition, which stays as the reference
  (``fused=False``, tested equal).

Deviations from the authors' code, on purpose: no FPS origin skip, nearest-first ball query
with zero-weighted padding (``geometry.sampling.ball_query``), and no skip branch in the
first layer (its input is constant ones, so IN would zero it and leave dead parameters).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn
from torch.autograd.function import once_differentiable

from multibody.geometry.interpolation import three_nn_interpolate
from multibody.geometry.sampling import (
    ball_query,
    farthest_point_sampling,
    gather_points,
    row_chunks,
)
from multibody.geometry.so3 import INTRA_KERNEL, cayley_table
from multibody.models.common import (
    BackboneOutput,
    anchors_for,
    instance_norm,
    instance_norm_leaky_relu,
)

# EPN's kpsphere24.ply: the origin and 23 KPConv-style points on a near-unit sphere.
_EPN24 = (
    (0, 0, 0), (.6299, -.2149, -.7423), (-.3022, .7119, -.6461), (-.2966, -.9471, -.1752),
    (.2247, .2260, .9405), (-.9917, .0428, .1434), (.5258, .7599, .4020),
    (-.2035, -.0206, -.9718), (.3777, .4709, -.8007), (.0201, -.8949, .4631),
    (.1504, .9692, -.1638), (-.6206, .2209, .7483), (-.7326, -.4753, -.4757),
    (-.1841, .7913, .5883), (-.7168, -.5765, .3743), (.5800, -.4954, .6381),
    (.0465, -.6561, -.7571), (.8635, .1413, .4999), (.5038, -.8428, -.1487),
    (-.6553, .7446, .0504), (.9561, -.2905, -.0871), (-.8158, .2253, -.5471),
    (-.2005, -.3558, .9158), (.8413, .4655, -.2484),
)  # fmt: skip
# Group orbits used as kernel shells: rotation angle (degrees) of the elements whose axes
# (both signs) form the orbit. 72 -> 12 icosahedron vertices.
_LAYOUT_AXES = {"ico13": (72,), "epn24": ()}
_MATCH_TOL = 1e-4


def _rotation_axes(angle_deg: float) -> torch.Tensor:
    """Unit axes (both signs) of the group elements with the given rotation angle. -> (M, 3)"""
    group = anchors_for(60).double()
    cos = (group.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2
    sel = group[(torch.rad2deg(torch.arccos(cos.clamp(-1, 1))) - angle_deg).abs() < 1]
    axes = torch.stack([sel[:, 2, 1] - sel[:, 1, 2], sel[:, 0, 2] - sel[:, 2, 0],
                        sel[:, 1, 0] - sel[:, 0, 1]], dim=-1)  # fmt: skip
    axes = axes / axes.norm(dim=-1, keepdim=True)
    axes = torch.cat([axes, -axes])
    keep = torch.cdist(axes, axes).triu(1).add(torch.tril(torch.ones(len(axes), len(axes)))).min(0)
    return axes[keep.values > _MATCH_TOL]


def kernel_points(layout: str) -> torch.Tensor:
    """Unit-scale kernel points (outer shell at norm 1), the origin first.

    layout: ``ico13`` (origin + 12 icosahedron vertices of the anchor group), ``epn24`` (EPN's
    kpsphere24, not closed under the group). -> (K, 3)
    """
    if layout not in _LAYOUT_AXES:
        raise ValueError(f"kernel_layout must be one of {sorted(_LAYOUT_AXES)}, got {layout!r}")
    if layout == "epn24":
        pts = torch.tensor(_EPN24, dtype=torch.float64)
        return (pts / pts.norm(dim=-1).max()).float()
    shells = [torch.zeros(1, 3, dtype=torch.float64)]
    shells += [_rotation_axes(angle) for angle in _LAYOUT_AXES[layout]]
    return torch.cat(shells).float()


def kernel_permutation(kernel: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor | None:
    """perm[a, j] with R_a k_j = k_perm[a, j] if the kernel set is closed under the anchors.

    kernel: (K, 3), anchors: (A, 3, 3) -> (A, K) long, or None when some R_a k_j is no kernel point.
    """
    rotated = torch.einsum("aij,kj->aki", anchors.double(), kernel.double())
    dist, perm = torch.cdist(rotated, kernel.double()[None].expand(len(anchors), -1, -1)).min(-1)
    return perm if bool((dist < _MATCH_TOL).all()) else None


def intra_kernel_indices(size: int) -> torch.Tensor:
    """The ``size`` anchor neighbours of the intra conv: EPN's 12, the smallest rotations first.

    -> (60, size) long, table[a, k] = idx(R_a S_k); right multiplication keeps equivariance.
    """
    if not 1 <= size <= len(INTRA_KERNEL):
        raise ValueError(f"intra_kernel must be in [1, {len(INTRA_KERNEL)}], got {size}")
    group = anchors_for(60)[list(INTRA_KERNEL)].double()
    angle = torch.arccos(((group.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1, 1))
    order = torch.argsort(angle.round(decimals=4), stable=True)[:size]
    return cayley_table()[:, torch.tensor(INTRA_KERNEL)[order]]


class Neighbourhood(NamedTuple):
    """Ball-query neighbours of a center set and their kernel weights.

    idx: (B, P, nn) into the support points; weights: (B, P, K, nn) when the kernel is closed
    under the anchors (shared by all anchors up to a permutation), else (B, P, A, K, nn).
    """

    idx: torch.Tensor
    weights: torch.Tensor


def neighbourhood(
    centers: torch.Tensor,
    support: torch.Tensor,
    radius: float,
    nsample: int,
    kernel: torch.Tensor,
    sigma: float,
    rotated_kernel: torch.Tensor | None,
    spread: int = 1,
) -> Neighbourhood:
    """Kernel weights relu(1 - |d - k|^2 / sigma), zero for padded neighbours.

    centers: (B, P, 3), support: (B, Q, 3), kernel: (K, 3) scaled; rotated_kernel: (A, K, 3)
    scaled, or None to use the anchor-free weights of a group-closed kernel; ``spread``: of
    :func:`~multibody.geometry.sampling.ball_query`.
    """
    idx, valid = ball_query(centers, support, radius, nsample, spread)
    rel = gather_points(support, idx) - centers[:, :, None]  # (B, P, nn, 3)
    pts = kernel if rotated_kernel is None else rotated_kernel.reshape(-1, 3)
    pts = pts.to(rel)
    # |d - k|^2 expanded so that the cross term is one matmul over all kernel points
    sq = rel.square().sum(-1, keepdim=True) + pts.square().sum(-1) - 2 * rel @ pts.T
    w = F.relu(1 - sq / sigma) * valid[..., None].to(rel)  # (B, P, nn, K or A*K)
    b, p, nn_ = idx.shape
    if rotated_kernel is None:
        return Neighbourhood(idx, w.transpose(2, 3))
    return Neighbourhood(idx, w.view(b, p, nn_, *rotated_kernel.shape[:2]).permute(0, 1, 3, 4, 2))


def _column_inverse(table: torch.Tensor) -> torch.Tensor:
    """inv[c, s] = the a with table[a, s] = c, for a table whose columns are permutations.

    table: (A, S) long -> (A, S) long; raises if a column is not a permutation of range(A).
    """
    a, size = table.shape
    if not bool((table.sort(dim=0).values == torch.arange(a)[:, None]).all()):
        raise ValueError("_column_inverse: a column of the table is not a permutation")
    cols = torch.arange(size).expand(a, size)
    inv = torch.empty_like(table)
    inv[table, cols] = torch.arange(a)[:, None].expand(a, size)
    return inv


class _InterConv(torch.autograd.Function):
    """Fused inter conv of a group-closed kernel: ``out = P(w @ x[rows]) @ weight`` by chunks.

    x: (R, A*C) support rows; rows: (M, nn) neighbour rows of the M centers; w: (M, K, nn)
    kernel weights (no gradient); pos: (A*K,) with ``per_kernel[a*K + j] = agg[pos]`` where
    ``agg`` is (K*A, C) kernel-major, ``inv_pos`` its inverse; weight: (K*C, C_out).
    -> (M, A, C_out). The per-kernel aggregate (M, A, K*C) is kept for the weight gradient;
    the neighbour gather (M, nn, A*C) is never stored.
    """

    @staticmethod
    def forward(ctx, x, rows, w, pos, inv_pos, weight):  # noqa: ANN001, ANN205
        m, nn_ = rows.shape
        k, ac = w.shape[1], x.shape[1]
        a = pos.numel() // k
        c = ac // a
        out = x.new_empty(m, a, weight.shape[1])
        per_kernel = x.new_empty(m, a * k, c)
        for sl in row_chunks(m, (nn_ + k) * ac * x.element_size()):
            n = sl.stop - sl.start
            grouped = x.index_select(0, rows[sl].reshape(-1)).view(n, nn_, ac)
            agg = torch.bmm(w[sl], grouped).view(n, k * a, c)
            torch.index_select(agg, 1, pos, out=per_kernel[sl])
            torch.mm(per_kernel[sl].view(n * a, k * c), weight, out=out[sl].view(n * a, -1))
        ctx.save_for_backward(rows, w, inv_pos, weight, per_kernel)
        ctx.support_rows = x.shape[0]
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # noqa: ANN001, ANN205
        rows, w, inv_pos, weight, per_kernel = ctx.saved_tensors
        m, a, co = grad.shape
        nn_, k = rows.shape[1], w.shape[1]
        c = weight.shape[0] // k
        flat = grad.contiguous().view(m * a, co)
        grad_x = grad_weight = None
        if ctx.needs_input_grad[5]:
            grad_weight = per_kernel.view(m * a, k * c).T @ flat
        if ctx.needs_input_grad[0]:
            grad_x = grad.new_zeros(ctx.support_rows, a * c)
            for sl in row_chunks(m, (nn_ + 2 * k) * a * c * grad.element_size()):
                n = sl.stop - sl.start
                d_kernel = flat[sl.start * a : sl.stop * a] @ weight.T  # (n*A, K*C)
                d_agg = d_kernel.view(n, a * k, c).index_select(1, inv_pos).view(n, k, a * c)
                d_grouped = torch.bmm(w[sl].transpose(1, 2), d_agg)  # (n, nn, A*C)
                grad_x.index_add_(0, rows[sl].reshape(-1), d_grouped.view(n * nn_, a * c))
        return grad_x, None, None, None, None, grad_weight


class _IntraConv(torch.autograd.Function):
    """Fused intra (group) conv: ``out[m, a] = sum_s y[m, table[a, s]] @ weight_s`` by chunks.

    y: (M, A, C); table: (A*S,) flat anchor-neighbour table whose columns are permutations;
    inv_table: (A*S,) flat :func:`_column_inverse` of it; weight: (S*C, C_out), rows
    (s, c) -> (M, A, C_out). The backward pass gathers the output gradient by the inverse
    table, dz~[m, c, s] = dz[m, inv[c, s]], once per chunk and gets both gradients from it:
    dy = dz~ @ stack_s(weight_s^T) and dweight = y^T @ dz~ (the same matmul shapes as
    autograd's, without its 12x scatter-add).
    """

    @staticmethod
    def forward(ctx, y, table, inv_table, weight):  # noqa: ANN001, ANN205
        m, a, c = y.shape
        out = y.new_empty(m, a, weight.shape[1])
        for sl in row_chunks(m, table.numel() * c * y.element_size()):
            n = sl.stop - sl.start
            grouped = y[sl].index_select(1, table).view(n * a, -1)
            torch.mm(grouped, weight, out=out[sl].view(n * a, -1))
        ctx.save_for_backward(y, inv_table, weight)
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # noqa: ANN001, ANN205
        y, inv_table, weight = ctx.saved_tensors
        m, a, c = y.shape
        co = weight.shape[1]
        size = inv_table.numel() // a
        grad = grad.contiguous()
        need_y, need_w = ctx.needs_input_grad[0], ctx.needs_input_grad[3]
        weight_t = weight.view(size, c, co).transpose(1, 2).reshape(size * co, c)
        grad_y = y.new_empty(m, a, c) if need_y else None
        grad_wt = y.new_zeros(c, size * co) if need_w else None
        for sl in row_chunks(m, inv_table.numel() * co * y.element_size()):
            n = sl.stop - sl.start
            spread = grad[sl].index_select(1, inv_table).view(n * a, size * co)
            if need_y:
                torch.mm(spread, weight_t, out=grad_y[sl].view(n * a, c))
            if need_w:
                grad_wt += y[sl].view(n * a, c).T @ spread
        grad_weight = None
        if need_w:
            grad_weight = grad_wt.view(c, size, co).transpose(0, 1).reshape(size * c, co)
        return grad_y, None, None, grad_weight


def _xavier(fan_in: int, fan_out: int) -> nn.Parameter:
    w = torch.empty(fan_in, fan_out)
    nn.init.xavier_normal_(w, gain=math.sqrt(2.0))
    return nn.Parameter(w)


class SeparableLayer(nn.Module):
    """One EPN separable layer: inter conv, intra conv, 1x1 skip (module docstring).

    Weights are stored as ``(K * C_in, C_out)``, flattened kernel-point-major (k * C_in + c).
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int,
        intra_idx: torch.Tensor | None,
        kernel_perm: torch.Tensor | None,
        skip: bool,
        negative_slope: float,
        norm_eps: float,
        fused: bool,
    ) -> None:
        super().__init__()
        self.inter_weight = _xavier(kernel_size * in_channels, out_channels)
        self.register_buffer("kernel_perm", kernel_perm, persistent=False)
        self.register_buffer("intra_idx", intra_idx, persistent=False)
        # flat permutation tables of the fused kernels (see _InterConv, _IntraConv)
        if kernel_perm is not None:
            num_anchors = kernel_perm.shape[0]
            pos = kernel_perm * num_anchors + torch.arange(num_anchors)[:, None]
            self.register_buffer("inter_pos", pos.reshape(-1), persistent=False)
            self.register_buffer("inter_inv", torch.argsort(pos.reshape(-1)), persistent=False)
        if intra_idx is not None:
            self.register_buffer("intra_flat", intra_idx.reshape(-1), persistent=False)
            self.register_buffer("intra_inv", _column_inverse(intra_idx).reshape(-1),
                                 persistent=False)  # fmt: skip
        self.fused = fused
        self.intra_weight = (
            None if intra_idx is None else _xavier(intra_idx.shape[1] * out_channels, out_channels)
        )
        self.skip_weight = _xavier(in_channels, out_channels) if skip else None
        self.negative_slope = negative_slope
        self.norm_eps = norm_eps

    def _act_norm(self, x: torch.Tensor) -> torch.Tensor:
        if self.fused:
            return instance_norm_leaky_relu(x, self.norm_eps, self.negative_slope)
        return F.leaky_relu(instance_norm(x, self.norm_eps), self.negative_slope)

    def inter(self, feats: torch.Tensor, nbhd: Neighbourhood) -> torch.Tensor:
        """feats: (B, Q, A, C) at the support points -> (B, P, A, C_out) at the centers."""
        b, q, a, c = feats.shape
        p = nbhd.idx.shape[1]
        weight = self.inter_weight.to(feats)
        # _InterConv gives no gradient to the kernel weights: coordinates that need one (never
        # in training) take the plain path
        if self.fused and self.kernel_perm is not None and not nbhd.weights.requires_grad:
            rows = nbhd.idx + q * torch.arange(b, device=feats.device)[:, None, None]
            out = _InterConv.apply(feats.reshape(b * q, a * c), rows.flatten(0, 1),
                                   nbhd.weights.flatten(0, 1).to(feats), self.inter_pos,
                                   self.inter_inv, weight)  # fmt: skip
            return out.view(b, p, a, -1)
        if self.kernel_perm is None:
            grouped = gather_points(feats, nbhd.idx).permute(0, 1, 3, 2, 4)  # (B, P, A, nn, C)
            per_kernel = nbhd.weights @ grouped  # (B, P, A, K, C)
        else:
            grouped = gather_points(feats.reshape(b, -1, a * c), nbhd.idx)  # (B, P, nn, A*C)
            agg = (nbhd.weights @ grouped).view(b, p, -1, a, c)  # (B, P, K, A, C)
            anchor = torch.arange(a, device=feats.device)[:, None]
            per_kernel = agg[:, :, self.kernel_perm, anchor]  # (B, P, A, K, C)
        return per_kernel.reshape(b, p, a, -1) @ weight

    def intra(self, feats: torch.Tensor) -> torch.Tensor:
        """feats: (B, P, A, C) -> (B, P, A, C): mixes each anchor with its group neighbours."""
        b, p, a, c = feats.shape
        weight = self.intra_weight.to(feats)
        if self.fused:
            out = _IntraConv.apply(feats.reshape(b * p, a, c), self.intra_flat, self.intra_inv,
                                   weight)  # fmt: skip
            return out.view(b, p, a, -1)
        return feats[:, :, self.intra_idx].reshape(b, p, a, -1) @ weight

    def forward(
        self, feats: torch.Tensor, nbhd: Neighbourhood, center_idx: torch.Tensor | None
    ) -> torch.Tensor:
        """feats: (B, Q, A, C_in); center_idx: (B, P) into Q, None if centers = support."""
        y = self._act_norm(self.inter(feats, nbhd))
        if self.intra_weight is not None:
            y = self._act_norm(self.intra(y))
        if self.skip_weight is None:
            return y
        centers = feats if center_idx is None else gather_points(feats, center_idx)
        return y + self._act_norm(centers @ self.skip_weight.to(feats))


_LAYER_KEYS = ("channels", "stride", "radius", "neighbors")


def _check_layers(layers: Sequence[Mapping]) -> list[dict]:
    if not layers:
        raise ValueError("backbone: `layers` must list at least one layer")
    out = []
    for i, spec in enumerate(layers):
        missing = [k for k in _LAYER_KEYS if k not in spec]
        if missing:
            raise ValueError(f"backbone: layers[{i}] lacks {missing}; each needs {_LAYER_KEYS}")
        spec = {k: spec[k] for k in _LAYER_KEYS}
        if spec["channels"] < 1 or spec["stride"] < 1 or spec["radius"] <= 0:
            raise ValueError(f"backbone: layers[{i}] = {spec} needs channels, stride >= 1 and "
                             "radius > 0")  # fmt: skip
        out.append(spec)
    return out


class PointConvStack(nn.Module):
    """A stack of separable point-conv layers over A anchors (A = 60: EPN, A = 1: KPConv-like).

    Args:
        radius: base ball radius (dataset units); a layer uses ``radius * layer.radius``.
        layers: per layer ``{channels, stride, radius, neighbors}``; a stride > 1 layer
            subsamples its input by FPS to ceil(P / stride) centers and starts a new level.
        num_anchors: 60 or 1.
        kernel_layout: see :func:`kernel_points`; ``kernel_ratio``: outer shell radius / radius.
        sigma_ratio: kernel width sigma = sigma_ratio * radius^2 (EPN: 0.5).
        intra_kernel: anchor neighbours of the intra conv (0: no intra conv).
        input_xyz: also feed R_a^T (x - mean x) as input features (non-equivariant use only;
            with the identity anchor it is the centred coordinates).
        feature_levels: which levels (Python indices) are interpolated to the input points
            and concatenated into ``feats``; interpolating (B, N, A, D) is memory-bound, so
            the budget configs use the coarsest level only.
        neighbor_spread: a layer's ``neighbors`` are spread evenly by distance rank over
            the ball's nearest ``neighbor_spread x neighbors`` points (1: the nearest), which
            widens its reach at the same convolution cost where the ball holds more points than
            that (the neighbour search keeps the larger candidate set).
        negative_slope, norm_eps: leaky ReLU slope and InstanceNorm epsilon.
        fused: use the chunked conv kernels and the fused norm + activation (speed only; the
            plain autograd composition, ``False``, computes the same to rounding).
    Input (B, N, 3) -> :class:`BackboneOutput`, features at the N points interpolated (3-NN,
    anchor-wise) from the ``feature_levels`` and concatenated: D = sum of their widths.
    """

    def __init__(
        self,
        radius: float,
        layers: Sequence[Mapping],
        num_anchors: int,
        kernel_layout: str,
        kernel_ratio: float,
        sigma_ratio: float,
        intra_kernel: int,
        input_xyz: bool,
        negative_slope: float,
        norm_eps: float,
        feature_levels: Sequence[int],
        fused: bool = True,
        neighbor_spread: int = 1,
    ) -> None:
        super().__init__()
        if not isinstance(neighbor_spread, int) or neighbor_spread < 1:
            raise ValueError(f"backbone: neighbor_spread must be an integer >= 1, got "
                             f"{neighbor_spread!r}")
        self.neighbor_spread = neighbor_spread
        if radius <= 0 or kernel_ratio <= 0 or sigma_ratio <= 0:
            raise ValueError(
                f"backbone: radius, kernel_ratio, sigma_ratio must be > 0, got "
                f"{radius}, {kernel_ratio}, {sigma_ratio}"
            )
        self.specs = _check_layers(layers)
        self.radius, self.kernel_ratio, self.sigma_ratio = radius, kernel_ratio, sigma_ratio
        self.input_xyz = input_xyz
        anchors = anchors_for(num_anchors)
        self.register_buffer("anchors", anchors, persistent=False)
        kernel = kernel_points(kernel_layout)
        self.register_buffer("kernel", kernel, persistent=False)
        perm = kernel_permutation(kernel, anchors)
        intra_idx = intra_kernel_indices(intra_kernel) if intra_kernel and num_anchors > 1 else None
        in_ch = 4 if input_xyz else 1
        self.layers = nn.ModuleList()
        for i, spec in enumerate(self.specs):
            layer = SeparableLayer(in_ch, spec["channels"], len(kernel), intra_idx, perm,
                                   skip=i > 0, negative_slope=negative_slope, norm_eps=norm_eps,
                                   fused=fused)  # fmt: skip
            self.layers.append(layer)
            in_ch = spec["channels"]
        # a level ends before each strided layer and at the end
        ends = [i + 1 == len(self.specs) or self.specs[i + 1]["stride"] > 1
                for i in range(len(self.specs))]  # fmt: skip
        self.level_dims = [s["channels"] for s, end in zip(self.specs, ends, strict=True) if end]
        try:
            self.feature_levels = sorted({range(len(self.level_dims))[i] for i in feature_levels})
        except IndexError as err:
            raise ValueError(f"backbone: feature_levels {list(feature_levels)} out of range for "
                             f"{len(self.level_dims)} levels") from err  # fmt: skip
        if not self.feature_levels:
            raise ValueError("backbone: feature_levels must name at least one level")
        self.out_dim = sum(self.level_dims[i] for i in self.feature_levels)
        self.num_anchors = num_anchors

    def _input_feats(self, points: torch.Tensor) -> torch.Tensor:
        b, n, _ = points.shape
        ones = points.new_ones(b, n, self.num_anchors, 1)
        if not self.input_xyz:
            return ones
        centered = points - points.mean(dim=1, keepdim=True)
        rotated = torch.einsum("aji,bnj->bnai", self.anchors.to(points), centered)
        return torch.cat([ones, rotated], dim=-1)

    def forward(self, points: torch.Tensor) -> BackboneOutput:
        if points.ndim != 3 or points.shape[-1] != 3:
            raise ValueError(f"backbone: points must be (B, N, 3), got {tuple(points.shape)}")
        xyz, feats = points, self._input_feats(points)
        levels: list[tuple[torch.Tensor, torch.Tensor]] = []
        nbhd: Neighbourhood | None = None
        nbhd_key = None
        for spec, layer in zip(self.specs, self.layers, strict=True):
            center_idx = None
            if spec["stride"] > 1:
                if xyz is not points:
                    levels.append((xyz, feats))
                m = math.ceil(xyz.shape[1] / spec["stride"])
                center_idx = farthest_point_sampling(xyz, m)
                centers = gather_points(xyz, center_idx)
            else:
                centers = xyz
            # consecutive stride-1 layers with the same ball share the kernel weights
            key = None if center_idx is not None else (spec["radius"], spec["neighbors"])
            if key is None or key != nbhd_key:
                nbhd, nbhd_key = self._neighbourhood(centers, xyz, spec), key
            feats = layer(feats, nbhd, center_idx)
            xyz = centers
        levels.append((xyz, feats))
        parts = [three_nn_interpolate(points, *levels[i]) for i in self.feature_levels]
        # a cat of one (B, N, A, D) tensor would only copy it
        return BackboneOutput(parts[0] if len(parts) == 1 else torch.cat(parts, dim=-1), levels)

    def _neighbourhood(self, centers: torch.Tensor, support: torch.Tensor, spec: dict):
        r = self.radius * spec["radius"]
        kernel = self.kernel * (self.kernel_ratio * r)
        rotated = None
        if self.layers[0].kernel_perm is None:
            rotated = torch.einsum("aij,kj->aki", self.anchors, kernel)
        return neighbourhood(centers, support, r, spec["neighbors"], kernel,
                             self.sigma_ratio * r * r, rotated, self.neighbor_spread)  # fmt: skip


class EPNBackbone(PointConvStack):
    """SE(3)-equivariant EPN backbone over the 60 icosahedral anchors (see module docstring)."""

    def __init__(
        self,
        radius: float,
        layers: Sequence[Mapping],
        num_anchors: int = 60,
        kernel_layout: str = "ico13",
        kernel_ratio: float = 0.7,
        sigma_ratio: float = 0.5,
        intra_kernel: int = 12,
        negative_slope: float = 0.01,
        norm_eps: float = 1e-5,
        feature_levels: Sequence[int] = (-1,),
        fused: bool = True,
        neighbor_spread: int = 1,
    ) -> None:
        if num_anchors != 60:
            raise ValueError(f"EPNBackbone: num_anchors must be 60, got {num_anchors}")
        super().__init__(radius, layers, num_anchors, kernel_layout, kernel_ratio, sigma_ratio,
                         intra_kernel, False, negative_slope, norm_eps, feature_levels,
                         fused, neighbor_spread)  # fmt: skip


class PointConvBackbone(PointConvStack):
    """Non-equivariant KPConv-style backbone (A = 1, kernel not rotated), same interface.

    For the "no SE(3) features" ablation: same layer structure without anchors or intra conv;
    with ``input_xyz`` the centred coordinates are input features, so it is not even
    rotation-invariant.
    """

    def __init__(
        self,
        radius: float,
        layers: Sequence[Mapping],
        kernel_layout: str = "ico13",
        kernel_ratio: float = 0.7,
        sigma_ratio: float = 0.5,
        input_xyz: bool = True,
        negative_slope: float = 0.01,
        norm_eps: float = 1e-5,
        feature_levels: Sequence[int] = (-1,),
        fused: bool = True,
        neighbor_spread: int = 1,
    ) -> None:
        super().__init__(radius, layers, 1, kernel_layout, kernel_ratio, sigma_ratio, 0,
                         input_xyz, negative_slope, norm_eps, feature_levels,
                         fused, neighbor_spread)  # fmt: skip
