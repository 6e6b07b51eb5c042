"""Part-level equivariant motion head (paper Section 3.3): per-slot rotation and translation.

Built as the authors built it, at a cost a CPU affords:

1. **Part features.** For each slot s and anchor a, every point's feature F[i, a] together
   with its position relative to the part's soft centre in the anchor's frame,
   ``R_a^T (x_i - c_s)``, goes through a shared linear layer and a ReLU; the mask-weighted
   maximum over the part's points (those whose most likely slot is s),
   ``V_s[a] = max_i m_is h_is[a]``, is the part's feature at anchor a. If the input is
   rotated by a group element H, F[i, a] becomes F[i, idx(H^T R_a)] and so does the
   relative position, so V[a] becomes V[idx(H^T R_a)]: the features stay
   equivariant, and they see the part's shape, which the backbone's local features alone do
   not.
2. **Anchor pairs.** For every pair (a of frame 1, b of frame 2) an MLP of ``(V1[a], V2[b])``
   gives a score and a residual rotation Q_ab (a quaternion). The pair proposes the motion
   ``R_b Q_ab R_a^T``: the part seen from anchor a in frame 1 looks like the part seen from
   anchor b in frame 2, up to Q. The residual lets the head express any rotation, not only
   the 60 anchors' (about 40 degrees apart). The MLP's first layer is a sum of a frame-1 and
   a frame-2 term, so the 3,600 pairs cost one broadcast add rather than 3,600 products. The
   score adds the correlation ``<V1[a], V2[b]>`` (features normalised over the anchors and
   channels) divided by a learned temperature, so that an untrained head already peaks at
   the true anchor motion.
3. **Readout.** The pairs with ``R_b R_a^T = R_g`` (one per anchor a) form candidate g;
   ``rot_logits[g]`` is the mean of their scores (with the correlation alone it peaks at the
   true g by Cauchy-Schwarz). Candidate g's rotation is the score-weighted mean of its pairs'
   motions, projected onto SO(3); the head returns the candidate with the best logit. All of
   it follows rotations of either input exactly for the group's rotations:
   R(H x1, x2) = R(x1, x2) H^T and R(x1, H x2) = H R(x1, x2).

The head pools frame 2's masks in frame 1's slot order: pass ``slots2`` (the frame-2 slot of
each frame-1 slot, :func:`multibody.motion.matching.match_slots`) when the two frames'
slots may differ.

Translation, the "probability-based part-level distance": with mask-probability-weighted
centroids c1 of frame 1 and c2 of frame 2, ``t = c2 - R c1`` aligns the soft part centres.

With a single anchor (non-equivariant backbone) there is one pair, and Q is the rotation.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from multibody.geometry.rotations import project_to_so3, quaternion_to_matrix
from multibody.geometry.so3 import cayley_table
from multibody.models.common import anchors_for
from multibody.motion.matching import permute_slots


def soft_centroids(points: torch.Tensor, masks: torch.Tensor, eps: float) -> torch.Tensor:
    """Mask-probability-weighted part centres. points: (B, N, 3), masks: (B, N, S) -> (B, S, 3)."""
    return (masks.transpose(1, 2) @ points) / (masks.sum(dim=1)[..., None] + eps)


def holds_points(masks: torch.Tensor) -> torch.Tensor:
    """Whether each slot is the most likely slot of some point: masks (B, N, S) -> (B, S)."""
    counts = torch.zeros(masks.shape[0], masks.shape[-1], device=masks.device)
    return counts.scatter_add_(1, masks.argmax(-1), torch.ones(masks.shape[:2],
                                                                device=masks.device)) > 0


def relative_max_pool(
    point_term: torch.Tensor,
    coord_weight: torch.Tensor,
    centroids: torch.Tensor,
    anchors: torch.Tensor,
    masks: torch.Tensor,
) -> torch.Tensor:
    """``V[s, a] = max_{i in s} m_is relu(P[i, a] - W R_a^T c_s)``: the masked max pool of a
    linear layer over (feature, ``R_a^T (x_i - c_s)``), where ``point_term`` P already holds
    the feature term, the bias and ``W R_a^T x_i``, so that only the centre term depends on
    the slot. Each point enters the pool of its own (argmax) slot only: one (B, N, A, D) term
    instead of one per slot, which made the head cost three times the backbone.

    point_term (B, N, A, D); coord_weight W (D, 3); centroids (B, S, 3); anchors (A, 3, 3);
    masks (B, N, S) -> (B, S, A, D), zero for a slot that holds no point.
    """
    b, n, a, d = point_term.shape
    centre = torch.einsum("aji,bsj,di->bsad", anchors, centroids, coord_weight)
    weight, slot = masks.max(dim=-1)  # (B, N)
    own = centre.gather(1, slot[..., None, None].expand(-1, -1, a, d))  # (B, N, A, D)
    values = weight[..., None, None] * (point_term - own).relu()
    pooled = values.new_zeros(b, masks.shape[-1], a, d)
    return pooled.scatter_reduce(1, slot[..., None, None].expand(-1, -1, a, d), values,
                                 reduce="amax", include_self=True)


class EquivariantMotionHead(nn.Module):
    """Per-slot rigid motion frame 1 -> frame 2 from equivariant features (module docstring).

    Args:
        feat_dim: D of the backbone's per-point features.
        num_anchors: 60, or 1 for a non-equivariant backbone.
        proj_dim: D' of the part features V.
        hidden_dim: width of the pair MLP (two hidden layers).
        init_temperature: initial temperature of the correlation term (learned, in log space).
        eps: guards mask sums and norms.
    Forward: pc1, pc2 (B, N, 3), feats1, feats2 (B, N, A, D), masks1, masks2 (B, N, S),
    optional slots2 (B, S) long -> dict(rot (B, S, 3, 3), trans (B, S, 3),
    rot_logits (B, S, A), rot_candidates (B, S, A, 3, 3): candidate g's rotation); the
    rotation of a slot that holds no point in a frame is the identity).
    """

    def __init__(
        self,
        feat_dim: int,
        num_anchors: int = 60,
        proj_dim: int = 16,
        hidden_dim: int = 32,
        init_temperature: float = 0.1,
        eps: float = 1e-6,
    ) -> None:
        super().__init__()
        if init_temperature <= 0:
            raise ValueError(f"motion_head: init_temperature must be > 0, got {init_temperature}")
        self.feat_dim, self.num_anchors, self.eps = feat_dim, num_anchors, eps
        self.register_buffer("anchors", anchors_for(num_anchors), persistent=False)
        self.point = nn.Linear(feat_dim + 3, proj_dim)
        self.pair1 = nn.Linear(proj_dim, hidden_dim)
        self.pair2 = nn.Linear(proj_dim, hidden_dim, bias=False)
        self.pair_product = nn.Linear(proj_dim, hidden_dim, bias=False)
        self.pair_mlp = nn.Sequential(
            nn.ReLU(), nn.Linear(hidden_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, 5)
        )
        with torch.no_grad():  # start with no score offset and the identity residual
            self.pair_mlp[-1].weight.mul_(0.01)
            self.pair_mlp[-1].bias.copy_(torch.tensor([0.0, 1.0, 0.0, 0.0, 0.0]))
        self.log_temperature = nn.Parameter(torch.tensor(math.log(init_temperature)))
        # candidate g's pairs: (a, idx(R_g R_a)), as flat indices a * A + b into (A, A)
        table = cayley_table() if num_anchors > 1 else torch.zeros(1, 1, dtype=torch.long)
        self.register_buffer("pair_index",
                             torch.arange(num_anchors)[None, :] * num_anchors + table,
                             persistent=False)  # fmt: skip

    def part_features(
        self, points: torch.Tensor, feats: torch.Tensor, masks: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(part features V (B, S, A, D'), soft centroids (B, S, 3)) of one frame."""
        anchors = self.anchors.to(points)
        centroids = soft_centroids(points, masks, self.eps)
        w_feat, w_coord = self.point.weight[:, :-3], self.point.weight[:, -3:]
        local = torch.einsum("aji,bnj->bnai", anchors, points)  # R_a^T x_i
        point_term = feats @ w_feat.T + local @ w_coord.T + self.point.bias
        return relative_max_pool(point_term, w_coord, centroids, anchors, masks), centroids

    def forward(
        self,
        pc1: torch.Tensor,
        pc2: torch.Tensor,
        feats1: torch.Tensor,
        feats2: torch.Tensor,
        masks1: torch.Tensor,
        masks2: torch.Tensor,
        slots2: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        if feats1.shape[-2:] != (self.num_anchors, self.feat_dim):
            raise ValueError(
                f"motion_head: expected features (B, N, {self.num_anchors}, {self.feat_dim}), "
                f"got {tuple(feats1.shape)}"
            )
        if slots2 is not None:
            masks2 = permute_slots(masks2, slots2)
        v1, c1 = self.part_features(pc1, feats1, masks1)
        v2, c2 = self.part_features(pc2, feats2, masks2)
        b, s, a = v1.shape[:3]
        unit1, unit2 = (v / (v.flatten(2).norm(dim=-1)[..., None, None] + self.eps)
                        for v in (v1, v2))  # fmt: skip
        corr = unit1 @ unit2.transpose(-1, -2)  # (B, S, A, A)
        # channel-wise products of the unit features, scaled to entries of order one
        product = unit1[:, :, :, None] * unit2[:, :, None] * v1[0, 0].numel()
        pair = self.pair_mlp(self.pair1(v1)[:, :, :, None] + self.pair2(v2)[:, :, None]
                             + self.pair_product(product))
        scores = corr / self.log_temperature.exp() + pair[..., 0]  # (B, S, A, A)
        residual = quaternion_to_matrix(pair[..., 1:])  # (B, S, A, A, 3, 3)
        index = self.pair_index.flatten()
        by_candidate = scores.flatten(2)[..., index].view(b, s, a, a)  # [g, a]
        rot_logits = by_candidate.sum(-1)
        weights = by_candidate.softmax(-1)
        # R_b Q R_a^T = R_g (R_a Q R_a^T) for b = idx(R_g R_a)
        anchors = self.anchors.to(v1)
        q = residual.flatten(2, 3)[:, :, index].view(b, s, a, a, 3, 3)
        conjugated = anchors @ q @ anchors.transpose(-1, -2)
        mean = project_to_so3(torch.einsum("bsga,bsgaij->bsgij", weights, conjugated))
        candidates = anchors[None, None] @ mean  # (B, S, G, 3, 3)
        best = rot_logits.argmax(-1)[..., None, None, None].expand(-1, -1, 1, 3, 3)
        rot = candidates.gather(2, best).squeeze(2)
        # a slot that holds no point in a frame has constant features, so its candidates tie
        # and the best one is arbitrary: the identity instead
        occupied = (holds_points(masks1) & holds_points(masks2))[..., None, None]
        rot = torch.where(occupied, rot, torch.eye(3, dtype=rot.dtype, device=rot.device))
        trans = c2 - (rot @ c1[..., None]).squeeze(-1)
        return {"rot": rot, "trans": trans, "rot_logits": rot_logits,
                "rot_candidates": candidates}
