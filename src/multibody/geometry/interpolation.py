"""Feature propagation between point sets (PointNet++'s FP interpolation)."""

from __future__ import annotations

import torch
from torch.autograd.function import once_differentiable

from multibody.geometry.sampling import gather_points, knn, row_chunks


class _WeightedRows(torch.autograd.Function):
    """``out[i] = sum_j w[i, j] src[rows[i, j]]`` in cache-sized chunks of output rows.

    src: (R, F); rows: (M, k) long; w: (M, k) without gradient -> (M, F). The same batched
    (1, k) @ (k, F) products as the unchunked composition (and so the same FLOPs), but the
    (M, k, F) gather lives one chunk at a time, in cache, and is not kept for the backward.
    """

    @staticmethod
    def forward(ctx, src, rows, w):  # noqa: ANN001, ANN205
        m, k = rows.shape
        out = src.new_empty(m, src.shape[1])
        for sl in row_chunks(m, k * src.shape[1] * src.element_size()):
            neigh = src.index_select(0, rows[sl].reshape(-1)).view(-1, k, src.shape[1])
            torch.bmm(w[sl].unsqueeze(1), neigh, out=out[sl].unsqueeze(1))
        ctx.save_for_backward(rows, w)
        ctx.src_rows = src.shape[0]
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad):  # noqa: ANN001, ANN205
        rows, w = ctx.saved_tensors
        k, f = rows.shape[1], grad.shape[1]
        grad_src = grad.new_zeros(ctx.src_rows, f)
        for sl in row_chunks(rows.shape[0], k * f * grad.element_size()):
            d_neigh = torch.bmm(w[sl].unsqueeze(2), grad[sl].unsqueeze(1))  # (n, k, F)
            grad_src.index_add_(0, rows[sl].reshape(-1), d_neigh.view(-1, f))
        return grad_src, None, None


def three_nn_interpolate(
    dst_xyz: torch.Tensor, src_xyz: torch.Tensor, src_feats: torch.Tensor, eps: float = 1e-8
) -> torch.Tensor:
    """Inverse-distance weighted average of the features of the 3 nearest source points.

    dst_xyz: (B, N, 3), src_xyz: (B, P, 3), src_feats: (B, P, *F) -> (B, N, *F).
    Weights are 1 / (d + eps), normalised to sum to 1 (d = Euclidean distance); with fewer
    than 3 source points all of them are used. The weights depend on distances only, so the
    result is a per-channel average: anchor axes in ``*F`` are carried along untouched.
    Chunked (:class:`_WeightedRows`) unless the weights need a gradient (coordinates that
    require grad), where the plain autograd composition is used.
    """
    if src_feats.shape[:2] != src_xyz.shape[:2]:
        raise ValueError(
            f"three_nn_interpolate: src_feats {tuple(src_feats.shape)} does not match "
            f"src_xyz {tuple(src_xyz.shape)} in (B, P)"
        )
    dist, idx = knn(dst_xyz, src_xyz, min(3, src_xyz.shape[1]))
    w = 1.0 / (dist + eps)
    w = (w / w.sum(dim=-1, keepdim=True)).to(src_feats.dtype)
    b, n, k = idx.shape
    p = src_feats.shape[1]
    flat = src_feats.reshape(b, p, -1)
    if w.requires_grad:
        neigh = gather_points(flat, idx)  # (B, N, k, F)
        # the weighted sum as a batched (1, k) @ (k, F) matmul avoids a broadcast temporary
        out = w.view(b, n, 1, k) @ neigh
    else:
        rows = idx + p * torch.arange(b, device=idx.device)[:, None, None]
        out = _WeightedRows.apply(flat.reshape(b * p, -1), rows.view(b * n, k), w.view(b * n, k))
    return out.view(b, n, *src_feats.shape[2:])
