"""Rotations and rigid motions in PyTorch: conversions, SO(3) projection, geodesics, composition.

Conventions (``docs/contracts.md``): a rigid motion ``(R, t)`` maps ``p`` to ``R p + t``;
rotations are ``(..., 3, 3)`` matrices, quaternions are ``(..., 4)`` in ``(w, x, y, z)`` order.

:func:`project_to_so3` has its own backward pass. PyTorch's SVD backward divides by
``s_i^2 - s_j^2`` and so returns NaN for repeated singular values (an empty or single-point
part in weighted Kabsch gives ``M ~ 0``). The rotation factor of the polar decomposition only
needs ``1 / (s_i + s_j)``, which stays finite for repeated values; we floor it at ``eps``.
"""

from __future__ import annotations

import torch


def _proper_svd(m: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """SVD ``m = U diag(s) V^T`` made proper: ``det(U V^T) = +1``, the sign moved into ``s[2]``.

    m: (..., 3, 3) -> U (..., 3, 3), s (..., 3) signed singular values, V (..., 3, 3).
    """
    u, s, vh = torch.linalg.svd(m)
    # det(U V^T) = -1 means the closest orthogonal matrix is a reflection; flipping the axis of
    # the smallest singular value gives the closest rotation instead.
    sign = torch.where(torch.det(u) * torch.det(vh) < 0, -1.0, 1.0).to(m.dtype)
    u = torch.cat([u[..., :2], u[..., 2:] * sign[..., None, None]], dim=-1)
    s = torch.cat([s[..., :2], s[..., 2:] * sign[..., None]], dim=-1)
    return u, s, vh.transpose(-1, -2)


class _ProjectToSO3(torch.autograd.Function):
    """Rotation factor of the polar decomposition with a backward that tolerates repeated s_i."""

    @staticmethod
    def forward(ctx, m: torch.Tensor, eps: float) -> torch.Tensor:
        u, s, v = _proper_svd(m)
        rot = u @ v.transpose(-1, -2)
        ctx.save_for_backward(rot, s, v)
        ctx.eps = eps
        return rot

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        rot, s, v = ctx.saved_tensors
        # m = R P with P = V diag(s) V^T; dR = R Omega, and skew(R^T dm) = Omega P + P Omega,
        # which in V's basis is Omega'_ij (s_i + s_j). Its adjoint is below.
        a = v.transpose(-1, -2) @ rot.transpose(-1, -2) @ grad @ v
        denom = (s[..., :, None] + s[..., None, :]).clamp(min=ctx.eps)
        inner = (a - a.transpose(-1, -2)) / denom
        return rot @ v @ inner @ v.transpose(-1, -2), None


def project_to_so3(m: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Closest rotation (Frobenius norm) to each matrix, via SVD; det is always +1.

    m: (..., 3, 3) -> (..., 3, 3), same dtype (the SVD runs in float64 for stability).
    ``eps`` floors ``s_i + s_j`` in the backward pass (units of ``m``), so gradients stay finite
    for rank-deficient ``m``; the projection itself is undefined only where ``s_2 + s_3 = 0``.
    """
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"project_to_so3: expected (..., 3, 3) matrices, got {tuple(m.shape)}")
    return _ProjectToSO3.apply(m.double(), eps).to(m.dtype)


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of quaternions (normalised first).

    q: (..., 4) as (w, x, y, z) -> (..., 3, 3).
    """
    if q.shape[-1] != 4:
        raise ValueError(
            f"quaternion_to_matrix: expected (..., 4) quaternions, got {tuple(q.shape)}"
        )
    w, x, y, z = (q / q.norm(dim=-1, keepdim=True)).unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def matrix_to_quaternion(rot: torch.Tensor) -> torch.Tensor:
    """Unit quaternions (w, x, y, z) of rotation matrices, with w >= 0.

    rot: (..., 3, 3) -> (..., 4). Uses the best-conditioned of the four closed forms per
    matrix (largest of 4w^2, 4x^2, 4y^2, 4z^2), so it is accurate near 180 degrees too.
    """
    if rot.shape[-2:] != (3, 3):
        raise ValueError(f"matrix_to_quaternion: expected (..., 3, 3), got {tuple(rot.shape)}")
    r = rot.reshape(*rot.shape[:-2], 9).unbind(-1)
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = r
    # 4 q_k^2 for k = w, x, y, z; the largest is at least 1, so dividing by it is safe.
    sq = torch.stack(
        [
            1 + m00 + m11 + m22,
            1 + m00 - m11 - m22,
            1 - m00 + m11 - m22,
            1 - m00 - m11 + m22,
        ],
        dim=-1,
    )
    # Row k: 4 q_k * (w, x, y, z).
    cand = torch.stack(
        [
            torch.stack([sq[..., 0], m21 - m12, m02 - m20, m10 - m01], dim=-1),
            torch.stack([m21 - m12, sq[..., 1], m10 + m01, m02 + m20], dim=-1),
            torch.stack([m02 - m20, m10 + m01, sq[..., 2], m12 + m21], dim=-1),
            torch.stack([m10 - m01, m20 + m02, m21 + m12, sq[..., 3]], dim=-1),
        ],
        dim=-2,
    )
    best = sq.argmax(dim=-1)
    q = torch.gather(cand, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def axis_angle_to_matrix(v: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of axis-angle vectors (direction = axis, norm = angle in radians).

    v: (..., 3) -> (..., 3, 3). Smooth at v = 0 (gradients included).
    """
    if v.shape[-1] != 3:
        raise ValueError(f"axis_angle_to_matrix: expected (..., 3) vectors, got {tuple(v.shape)}")
    theta = v.norm(dim=-1, keepdim=True)
    # sin(theta / 2) / theta = sinc(theta / (2 pi)) / 2 is analytic at 0, unlike v / |v|.
    half = 0.5 * torch.sinc(theta / (2 * torch.pi))
    return quaternion_to_matrix(torch.cat([torch.cos(theta / 2), half * v], dim=-1))


def geodesic_angle(r1: torch.Tensor, r2: torch.Tensor) -> torch.Tensor:
    """Angle (radians, in [0, pi]) of the relative rotation ``r1^T r2``.

    r1, r2: (..., 3, 3) broadcastable -> (...). Computed as atan2(sin, cos) from the skew and
    trace parts, which is accurate at 0 and at pi (acos of the trace is not) and never NaN.
    """
    rel = r1.transpose(-1, -2) @ r2
    cos = (rel.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    skew = torch.stack(
        [rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
         rel[..., 1, 0] - rel[..., 0, 1]],
        dim=-1,
    )  # fmt: skip
    sq = (skew * skew).sum(-1)
    # Double `where` keeps the gradient of sqrt finite (zero) at the identity.
    nonzero = sq > 0
    sin = torch.where(nonzero, torch.sqrt(torch.where(nonzero, sq, 1.0)), 0.0) / 2
    return torch.atan2(sin, cos)


def random_rotation(
    shape: tuple[int, ...] | torch.Size,
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Rotations drawn uniformly (Haar measure) from SO(3): ``(*shape, 3, 3)``.

    A normalised 4-D Gaussian is uniform on the unit quaternions, which double-cover SO(3)
    uniformly.
    """
    q = torch.randn(*shape, 4, generator=generator, dtype=torch.float64)
    return quaternion_to_matrix(q).to(dtype)


def apply_rigid(points: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor) -> torch.Tensor:
    """Move the points by every part's motion: ``R_s p + t_s``.

    points: (B, N, 3) (or (B, S, N, 3), one cloud per part), rot: (B, S, 3, 3),
    trans: (B, S, 3) -> (B, S, N, 3).
    """
    if rot.dim() != 4 or rot.shape[-2:] != (3, 3) or trans.shape != rot.shape[:-1]:
        raise ValueError(
            f"apply_rigid: expected rot (B, S, 3, 3) and trans (B, S, 3), "
            f"got {tuple(rot.shape)} and {tuple(trans.shape)}"
        )
    if points.dim() == 3:
        moved = torch.einsum("bsij,bnj->bsni", rot, points)
    elif points.dim() == 4:
        moved = torch.einsum("bsij,bsnj->bsni", rot, points)
    else:
        raise ValueError(
            f"apply_rigid: points must be (B, N, 3) or (B, S, N, 3), got {tuple(points.shape)}"
        )
    return moved + trans[:, :, None, :]


def part_residuals(
    points: torch.Tensor, target: torch.Tensor, rot: torch.Tensor, trans: torch.Tensor
) -> torch.Tensor:
    """|| R_s p_i + t_s - p'_i || for every part and point: points, target (B, N, 3),
    rot (B, S, 3, 3), trans (B, S, 3) -> (B, S, N)."""
    return (apply_rigid(points, rot, trans) - target.unsqueeze(1)).norm(dim=-1)


def compose_rigid(
    rot2: torch.Tensor, trans2: torch.Tensor, rot1: torch.Tensor, trans1: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """``T2 o T1`` (T1 first), like the matrix product ``T2 @ T1`` of homogeneous matrices.

    rot*: (..., 3, 3), trans*: (..., 3) -> (R2 R1 (..., 3, 3), R2 t1 + t2 (..., 3)).
    """
    return rot2 @ rot1, (rot2 @ trans1[..., None])[..., 0] + trans2


def invert_rigid(rot: torch.Tensor, trans: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse motion ``(R^T, -R^T t)``. rot: (..., 3, 3), trans: (..., 3)."""
    rot_t = rot.transpose(-1, -2)
    return rot_t, -(rot_t @ trans[..., None])[..., 0]


def rigid_flow(
    points: torch.Tensor,
    masks: torch.Tensor,
    rot: torch.Tensor,
    trans: torch.Tensor,
    hard: bool = False,
) -> torch.Tensor:
    """Flow implied by part masks and motions: sum_s m_is (R_s p_i + t_s) - p_i.

    points: (B, N, 3); masks: (B, N, S); rot: (B, S, 3, 3); trans: (B, S, 3) -> (B, N, 3).
    ``hard`` uses the argmax slot of each point (the union over parts of the paper's eq. 6).
    """
    if hard:
        masks = torch.nn.functional.one_hot(masks.argmax(-1), masks.shape[-1]).to(points.dtype)
    moved = apply_rigid(points, rot, trans)  # (B, S, N, 3)
    return torch.einsum("bns,bsnc->bnc", masks, moved) - points
