"""Feature propagation between point sets (PointNet++'s FP interpolation)."""

from __future__ import annotations

import torch

from multibody.geometry.sampling import gather_points, knn


def three_nn_interpolate(
    dst_xyz: torch.Tensor, src_xyz: torch.Tensor, src_feats: torch.Tensor, eps: float = 1e-8
) -> torch.Tensor:
    """Inverse-distance weighted average of the features of the 3 nearest source points.

    dst_xyz: (B, N, 3), src_xyz: (B, P, 3), src_feats: (B, P, *F) -> (B, N, *F).
    Weights are 1 / (d + eps), normalised to sum to 1 (d = Euclidean distance); with fewer
    than 3 source points all of them are used. The weights depend on distances only, so the
    result is a per-channel average: anchor axes in ``*F`` are carried along untouched.
    """
    if src_feats.shape[:2] != src_xyz.shape[:2]:
        raise ValueError(
            f"three_nn_interpolate: src_feats {tuple(src_feats.shape)} does not match "
            f"src_xyz {tuple(src_xyz.shape)} in (B, P)"
        )
    dist, idx = knn(dst_xyz, src_xyz, min(3, src_xyz.shape[1]))
    w = 1.0 / (dist + eps)
    w = w / w.sum(dim=-1, keepdim=True)
    b, n, k = idx.shape
    neigh = gather_points(src_feats.reshape(b, src_feats.shape[1], -1), idx)  # (B, N, k, F)
    # the weighted sum as a batched (1, k) @ (k, F) matmul avoids a broadcast temporary
    out = w.to(neigh.dtype).view(b, n, 1, k) @ neigh
    return out.view(b, n, *src_feats.shape[2:])
