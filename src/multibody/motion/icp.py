"""Object-aware ICP (OGC, Song et al. 2022): refine a flow into one rigid motion per part.

Each iteration moves frame 1 by the current flow, finds for every moved point a soft
correspondence in frame 2 among the points of its own part only,

    c_ij = softmax_j(-||p_i + d_i - q_j|| / temperature) * <m1_i, m2_j>, renormalised over j,

sets the flow to ``sum_j c_ij q_j - p_i``, and replaces it by the flow of one rigid motion
per part, fitted to it by weighted Kabsch over frame 1's masks. Frame 2's slots must already
be those of frame 1 (:func:`multibody.motion.matching.align_slots`).

Deviation from OGC's code: the part restriction is added in log space, and a point with no
frame-2 point of its part (an empty or vanished slot) keeps its current target. OGC
multiplies the softmax by the consistency and renormalises, which is the same wherever the
product does not underflow, but sends such points to the origin.
"""

from __future__ import annotations

import torch

from multibody.geometry.rotations import rigid_flow
from multibody.geometry.sampling import pairwise_sq_dist, row_chunks
from multibody.motion.fitting import robust_kabsch

#: temporaries of one correspondence row: distances, consistency, logits, weights
_ROW_TEMPORARIES = 4


def part_correspondences(
    moved: torch.Tensor,
    pc2: torch.Tensor,
    masks1: torch.Tensor,
    masks2: torch.Tensor,
    temperature: float,
    eps: float = 1e-8,
) -> torch.Tensor:
    """Soft correspondence targets in frame 2 of the moved points of frame 1, restricted to
    their own part (module docstring). moved (B, N, 3), pc2 (B, M, 3), masks1 (B, N, S),
    masks2 (B, M, S) -> (B, N, 3).

    The (N, M) correspondence matrix is built in row chunks that fit
    :data:`multibody.geometry.sampling.CHUNK_BYTES` with all their temporaries, so memory
    stays O(M) per row: an 8192-point pair needs tens of MiB, not the 1 GiB of full matrices.
    """
    if not temperature > 0:
        raise ValueError(f"part_correspondences: temperature must be > 0, got {temperature}")
    b, m = pc2.shape[:2]
    targets = []
    row_bytes = b * m * moved.element_size() * _ROW_TEMPORARIES
    for rows in row_chunks(moved.shape[1], row_bytes):
        logits = -pairwise_sq_dist(moved[:, rows], pc2).sqrt() / temperature  # (B, R, M)
        consistency = masks1[:, rows] @ masks2.transpose(1, 2)  # (B, R, M)
        has_part = consistency.sum(-1, keepdim=True) > eps
        logits = logits + consistency.clamp_min(1e-30).log()
        weights = torch.where(has_part, logits, 0.0).softmax(dim=-1)
        targets.append(torch.where(has_part, weights @ pc2, moved[:, rows]))
    return torch.cat(targets, dim=1)


def object_aware_icp(
    pc1: torch.Tensor,
    pc2: torch.Tensor,
    flow: torch.Tensor,
    masks1: torch.Tensor,
    masks2: torch.Tensor,
    iters: int = 20,
    temperature: float = 0.01,
    robust_iters: int = 0,
    robust_scale: float = 0.02,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``iters`` rounds of object-aware ICP from ``flow`` (module docstring).

    pc1 (B, N, 3), pc2 (B, M, 3), flow (B, N, 3), masks1 (B, N, S), masks2 (B, M, S) with
    frame 1's slot order -> flow (B, N, 3), rot (B, S, 3, 3), trans (B, S, 3) of the last
    fit. ``robust_iters`` > 0 fits each round's motions by :func:`robust_kabsch` (OGC: 0).
    """
    if iters < 1:
        raise ValueError(f"object_aware_icp: iters must be >= 1, got {iters}")
    for _ in range(iters):
        target = part_correspondences(pc1 + flow, pc2, masks1, masks2, temperature)
        rot, trans = robust_kabsch(pc1, target, masks1, robust_iters, robust_scale)
        flow = rigid_flow(pc1, masks1, rot, trans)
    return flow, rot, trans
