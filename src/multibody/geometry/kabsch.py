"""Weighted Kabsch: the rigid motion of each part that best maps ``src`` onto ``dst``.

Used on ``(p_i, p_i + d_i)`` with the soft masks as weights to turn a flow field into one
rigid motion per slot (paper Section 3.3).
"""

from __future__ import annotations

import torch

from multibody.geometry.rotations import project_to_so3


def weighted_kabsch(
    src: torch.Tensor,
    dst: torch.Tensor,
    weights: torch.Tensor,
    eps: float = 1e-8,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per part ``s``, ``(R_s, t_s) = argmin sum_i w_si ||R src_i + t - dst_i||^2``, det R = +1.

    src, dst: (B, N, 3) or (B, S, N, 3) (one correspondence set per part);
    weights: (B, S, N), >= 0 -> R: (B, S, 3, 3), t: (B, S, 3), in the dtype of ``src``.

    Robust by construction: clouds are centred (in float64) before the covariance, so huge
    coordinates do not cancel; the covariance of the normalised weights gets a ridge
    ``eps * I`` (units: length^2), so a single point gives R = I with t = dst - src, and a
    collinear or coplanar part gives the smallest rotation consistent with it; an empty part
    (weights summing to <= ``eps``) gives R = I, t = 0. Gradients stay finite on all of these
    (for degenerate parts they scale like 1 / eps, as the rotation about a line is undefined).
    """
    if weights.dim() != 3:
        raise ValueError(f"weighted_kabsch: weights must be (B, S, N), got {tuple(weights.shape)}")
    if src.shape != dst.shape:
        raise ValueError(
            f"weighted_kabsch: src and dst shapes differ: {tuple(src.shape)} vs {tuple(dst.shape)}"
        )
    b, s, n = weights.shape
    if src.shape not in ((b, n, 3), (b, s, n, 3)):
        raise ValueError(
            f"weighted_kabsch: src must be ({b}, {n}, 3) or ({b}, {s}, {n}, 3) to match "
            f"weights {tuple(weights.shape)}, got {tuple(src.shape)}"
        )
    if src.dim() == 3:
        src, dst = src[:, None], dst[:, None]
    dtype = src.dtype
    src, dst, w = src.double(), dst.double(), weights.double()

    w_sum = w.sum(-1, keepdim=True)  # (B, S, 1)
    w = w / w_sum.clamp(min=eps)
    c_src = (w[..., None] * src).sum(-2)  # (B, S, 3)
    c_dst = (w[..., None] * dst).sum(-2)
    # Cross-covariance sum_i w_i (dst_i - c_dst)(src_i - c_src)^T, whose polar rotation is R.
    weighted_dst = w[..., None] * (dst - c_dst[..., None, :])
    cov = weighted_dst.transpose(-1, -2) @ (src - c_src[..., None, :])  # (B, S, 3, 3)
    eye = torch.eye(3, dtype=cov.dtype)
    rot = project_to_so3(cov + eps * eye, eps=eps)
    trans = c_dst - (rot @ c_src[..., None])[..., 0]
    # An empty part has no motion to speak of: identity, and no (1 / eps) gradient into its
    # weights.
    nonempty = w_sum > eps  # (B, S, 1)
    rot = torch.where(nonempty[..., None], rot, eye)
    trans = torch.where(nonempty, trans, 0.0)
    return rot.to(dtype), trans.to(dtype)
