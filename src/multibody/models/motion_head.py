"""Part-level equivariant motion head (paper Section 3.3): per-slot rotation and translation.

Rotation, by a group correlation that is exactly equivariant and cheap. Per slot s and frame,
mask-pooled features V (A, D) are projected anchor-wise (a shared D -> D' linear map keeps
equivariance) and normalised over (A, D). If frame 2 is frame 1 moved by G = R_g, the
backbone gives F2[a] = F1[pi_g(a)] with pi_g(a) = idx(R_g^T R_a), hence
V2[idx(R_g R_b)] = V1[b] for all b. The score of candidate g is therefore the correlation

    score(g) = sum_b <V1[b], V2[idx(R_g R_b)]>,

read from the paper's correlation C = V1 V2^T (A x A) along the Cayley table; by
Cauchy-Schwarz it peaks at the true g. Rotating frame 1 by H maps score(g) to the candidate
R_g H^T, rotating frame 2 by H to H R_g, so argmax and softmax follow the input rotations
exactly. ``rot_logits = score / T`` (T learned). The rotation (``readout``): ``mean``
(default) averages all 60 candidates by their softmax weights; ``local`` takes the best
candidate g* and the softmax-weighted mean of the 13 candidates around it (g* R_n for n the
identity and the 12 rotations by 72 degrees, the group's nearest shell); either is projected
onto SO(3) (SVD, det +1). The 72-degree rotations are a conjugacy class of the group, so the
shell around g* moves with g* under both input rotations and the local readout stays exactly
equivariant; unlike the global mean it never blends rotations 120-180 degrees apart. Measured
with GT masks (scripts/probe_motion_head.py, docs/findings.md) its mean error was nevertheless
higher: while the top candidate is wrong for about half the parts, it commits to it. The
group correlation replaces the authors' 60 x 60 pairwise MLP (1.2 GMAC per frame pair), which
the compute budget cannot afford.

With a single anchor (non-equivariant backbone), a small MLP regresses a quaternion from the
pooled features of both frames instead, and ``rot_logits`` is zero.

Translation, the "probability-based part-level distance": with mask-probability-weighted
centroids c1 = sum_i m1_i x1_i / sum_i m1_i of frame 1 and c2 of frame 2 (slot s in both
frames is the same part), t = c2 - R c1 minimises sum_s |R c1 + t - c2|^2, i.e. it aligns the
soft part centres.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from multibody.geometry.rotations import geodesic_angle, project_to_so3, quaternion_to_matrix
from multibody.geometry.so3 import IDENTITY_INDEX, cayley_table
from multibody.models.common import anchors_for

_POOL = ("max", "mean")
_READOUT = ("local", "mean")
#: rotations closer to the identity than this form the candidate shell of the local readout:
#: the identity and the 12 rotations by 72 degrees (the next ones are at 120 degrees)
_SHELL_ANGLE = math.radians(90.0)


def masked_pool(feats: torch.Tensor, masks: torch.Tensor, mode: str, eps: float) -> torch.Tensor:
    """Per-slot pooling of mask-weighted point features.

    feats: (B, N, A, D), masks: (B, N, S) -> (B, S, A, D). ``max``: max_i m_i f_i (the paper's
    choice; a loop over slots keeps memory at one (B, N, A, D) product); ``mean``:
    sum_i m_i f_i / sum_i m_i, one matmul.
    """
    if mode == "mean":
        pooled = torch.einsum("bns,bnad->bsad", masks, feats)
        return pooled / (masks.sum(dim=1)[..., None, None] + eps)
    return torch.stack(
        [(masks[:, :, s, None, None] * feats).amax(dim=1) for s in range(masks.shape[-1])], dim=1
    )


def soft_centroids(points: torch.Tensor, masks: torch.Tensor, eps: float) -> torch.Tensor:
    """Mask-probability-weighted part centres. points: (B, N, 3), masks: (B, N, S) -> (B, S, 3)."""
    return (masks.transpose(1, 2) @ points) / (masks.sum(dim=1)[..., None] + eps)


class EquivariantMotionHead(nn.Module):
    """Per-slot rigid motion frame 1 -> frame 2 from equivariant features (module docstring).

    Args:
        feat_dim: D of the backbone's per-point features.
        num_anchors: 60, or 1 for a non-equivariant backbone (quaternion regression).
        proj_dim: D' of the anchor-wise projection before the correlation.
        pool: ``max`` or ``mean`` (see :func:`masked_pool`).
        readout: ``local`` or ``mean``, how the rotation is read from the scores (above).
        init_temperature: initial softmax temperature of the scores (learned, in log space).
        hidden_dim: hidden width of the quaternion MLP (A = 1 only).
        eps: guards mask sums and norms.
    Forward: pc1, pc2 (B, N, 3), feats1, feats2 (B, N, A, D), masks1, masks2 (B, N, S) ->
    dict(rot (B, S, 3, 3), trans (B, S, 3), rot_logits (B, S, A)).
    """

    def __init__(
        self,
        feat_dim: int,
        num_anchors: int = 60,
        proj_dim: int = 32,
        pool: str = "max",
        readout: str = "mean",
        init_temperature: float = 0.1,
        hidden_dim: int = 64,
        eps: float = 1e-6,
    ) -> None:
        super().__init__()
        if pool not in _POOL:
            raise ValueError(f"motion_head: pool must be one of {_POOL}, got {pool!r}")
        if readout not in _READOUT:
            raise ValueError(f"motion_head: readout must be one of {_READOUT}, got {readout!r}")
        if init_temperature <= 0:
            raise ValueError(f"motion_head: init_temperature must be > 0, got {init_temperature}")
        self.feat_dim, self.num_anchors, self.pool, self.eps = feat_dim, num_anchors, pool, eps
        self.readout = readout
        self.register_buffer("anchors", anchors_for(num_anchors), persistent=False)
        self.proj = nn.Linear(feat_dim, proj_dim, bias=False)
        if num_anchors > 1:
            self.log_temperature = nn.Parameter(torch.tensor(math.log(init_temperature)))
            # flat index b * A + idx(R_g R_b) into C (A x A), for each (g, b)
            table = cayley_table()
            flat = torch.arange(num_anchors)[None, :] * num_anchors + table
            self.register_buffer("corr_index", flat, persistent=False)
            # shell[g] = idx(R_g R_n) for the identity and the 72-degree rotations n
            group = anchors_for(num_anchors)
            near = geodesic_angle(group, group[IDENTITY_INDEX].expand_as(group)) < _SHELL_ANGLE
            self.register_buffer("shell", table[:, near], persistent=False)
            self.quat = None
        else:
            self.quat = nn.Sequential(
                nn.Linear(2 * proj_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, 4)
            )
            with torch.no_grad():  # start at the identity rotation
                self.quat[-1].weight.mul_(0.01)
                self.quat[-1].bias.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))

    def _part_features(self, feats: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
        """(B, N, A, D), (B, N, S) -> (B, S, A, D') projected, unit norm over (A, D')."""
        v = self.proj(masked_pool(feats, masks, self.pool, self.eps))
        return v / (v.flatten(2).norm(dim=-1)[..., None, None] + self.eps)

    def rotation_scores(self, v1: torch.Tensor, v2: torch.Tensor) -> torch.Tensor:
        """score(g) = sum_b <V1[b], V2[idx(R_g R_b)]>. v1, v2: (B, S, A, D') -> (B, S, A)."""
        corr = v1 @ v2.transpose(-1, -2)  # (B, S, A, A): C[b, c] = <V1[b], V2[c]>
        return corr.flatten(2)[..., self.corr_index].sum(dim=-1)

    def read_rotation(self, logits: torch.Tensor) -> torch.Tensor:
        """Rotation from candidate logits (``readout``). logits: (B, S, A) -> (B, S, 3, 3)."""
        anchors = self.anchors.to(logits)
        if self.readout == "mean":
            return project_to_so3(torch.einsum("bsa,aij->bsij", logits.softmax(-1), anchors))
        shell = self.shell[logits.argmax(dim=-1)]  # (B, S, 13) candidates around the best
        weights = logits.gather(-1, shell).softmax(dim=-1)
        return project_to_so3(torch.einsum("bsk,bskij->bsij", weights, anchors[shell]))

    def forward(
        self,
        pc1: torch.Tensor,
        pc2: torch.Tensor,
        feats1: torch.Tensor,
        feats2: torch.Tensor,
        masks1: torch.Tensor,
        masks2: torch.Tensor,
    ) -> dict[str, torch.Tensor]:
        if feats1.shape[-2:] != (self.num_anchors, self.feat_dim):
            raise ValueError(
                f"motion_head: expected features (B, N, {self.num_anchors}, {self.feat_dim}), "
                f"got {tuple(feats1.shape)}"
            )
        v1, v2 = self._part_features(feats1, masks1), self._part_features(feats2, masks2)
        b, s = v1.shape[:2]
        if self.quat is None:
            logits = self.rotation_scores(v1, v2) / self.log_temperature.exp()
            rot = self.read_rotation(logits)
        else:
            q = self.quat(torch.cat([v1.flatten(2), v2.flatten(2)], dim=-1))
            rot = quaternion_to_matrix(q)
            logits = v1.new_zeros(b, s, 1)
        c1 = soft_centroids(pc1, masks1, self.eps)
        c2 = soft_centroids(pc2, masks2, self.eps)
        trans = c2 - (rot @ c1[..., None]).squeeze(-1)
        return {"rot": rot, "trans": trans, "rot_logits": logits}
