"""Point-level invariant segmentation head (paper Section 3.3) with an OGC-style slot decoder."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from multibody.geometry.interpolation import three_nn_interpolate
from multibody.models.common import anchors_for, rotated_centered_xyz

_INVARIANCE = ("point", "global")


class InvariantSegHead(nn.Module):
    """Soft rigid masks from anchor-pooled (rotation-invariant) backbone features.

    Per level l with features theta (B, P, A, C): selection logits from a 1x1 conv on
    [theta_a, R_a^T (x - mean x)], w = softmax over anchors, u = sum_a w_a theta_a (B, P, C).
    With a single anchor (non-equivariant backbone) u = theta.
    ``invariance="point"`` selects per point (the paper's point-level invariance);
    ``"global"`` softmaxes the point-mean of the logits, one selection per cloud (ablation).
    Rotating the input by an anchor permutes theta and the rotated coordinates alike, so u
    is invariant; raw coordinates never enter. The u of all levels are propagated to the N
    input points (3-NN), concatenated and embedded by an MLP; learned slot queries attend to
    the points through a small transformer decoder, and the mask is
    softmax over slots of cos(point embedding, slot) / temperature.

    Args:
        level_dims: channel widths of the backbone levels used (in the backbone's order).
        num_anchors: A of the backbone features (60, or 1 for a non-equivariant backbone).
        num_slots: S; embed_dim, decoder_layers, num_heads, ffn_dim, dropout: the decoder.
        temperature: of the cosine softmax (OGC: 0.05).
        position_encoding: append each point's position in a cloud-level canonical frame
            (off, as in every config: it lets the head memorise the training layouts).
    Input points (B, N, 3) and levels [(xyz (B, P, 3), feats (B, P, A, C))] -> (B, N, S).
    """

    def __init__(
        self,
        level_dims: Sequence[int],
        num_slots: int,
        num_anchors: int = 60,
        invariance: str = "point",
        embed_dim: int = 64,
        decoder_layers: int = 2,
        num_heads: int = 4,
        ffn_dim: int = 128,
        dropout: float = 0.0,
        temperature: float = 0.05,
        norm_eps: float = 1e-5,
        position_encoding: bool = False,
    ) -> None:
        super().__init__()
        if invariance not in _INVARIANCE:
            raise ValueError(
                f"seg_head: invariance must be one of {_INVARIANCE}, got {invariance!r}"
            )
        if num_slots < 1 or temperature <= 0:
            raise ValueError(f"seg_head: need num_slots >= 1 and temperature > 0, got "
                             f"{num_slots}, {temperature}")  # fmt: skip
        self.level_dims = list(level_dims)
        self.invariance = invariance
        self.temperature = temperature
        self.norm_eps = norm_eps
        self.position_encoding = position_encoding
        self.register_buffer("anchors", anchors_for(num_anchors), persistent=False)
        # no bias: a constant shift of all anchors' logits cancels in the softmax; a single
        # anchor needs no selection at all
        self.selectors = nn.ModuleList(
            nn.Linear(c + 3, 1, bias=False) for c in self.level_dims if num_anchors > 1
        )
        self.embed = nn.Sequential(
            nn.Linear(sum(self.level_dims) + 3 * position_encoding, embed_dim),
            nn.ReLU(),
            nn.Linear(embed_dim, embed_dim),
        )
        self.slots = nn.Parameter(torch.randn(num_slots, embed_dim) * embed_dim**-0.5)
        layer = nn.TransformerDecoderLayer(
            embed_dim, num_heads, ffn_dim, dropout, batch_first=True, norm_first=True
        )
        self.decoder = nn.TransformerDecoder(layer, decoder_layers)
        self.point_proj = nn.Linear(embed_dim, embed_dim)
        self.slot_proj = nn.Linear(embed_dim, embed_dim)

    def selection_logits(self, level: int, xyz: torch.Tensor, feats: torch.Tensor) -> torch.Tensor:
        """Anchor selection logits (B, P, A) of one level from [theta_a, R_a^T (x - mean x)]."""
        rel = rotated_centered_xyz(xyz, self.anchors)  # (B, P, A, 3)
        return self.selectors[level](torch.cat([feats, rel], dim=-1)).squeeze(-1)

    def invariant_features(
        self, level: int, xyz: torch.Tensor, feats: torch.Tensor
    ) -> torch.Tensor:
        """u = sum_a softmax_a(logit) theta_a. xyz: (B, P, 3), feats: (B, P, A, C) -> (B, P, C)."""
        if not self.selectors:
            return feats[:, :, 0]
        logits = self.selection_logits(level, xyz, feats)
        if self.invariance == "global":
            logits = logits.mean(dim=1, keepdim=True)
        w = logits.softmax(dim=-1)  # (B, P or 1, A)
        return (w.expand(*feats.shape[:3]).unsqueeze(-2) @ feats).squeeze(-2)

    def canonical_positions(
        self, points: torch.Tensor, levels: Sequence[tuple[torch.Tensor, torch.Tensor]]
    ) -> torch.Tensor:
        """Each input point's position in one cloud-level canonical frame, (B, N, 3).

        The frame is the softmax mix over anchors of the point-mean selection logits of the
        coarsest level: sum_a w_a R_a^T (x - mean x). Rotating the input by an anchor permutes
        w and R_a^T x alike, so this is invariant, yet it tells the head where a point lies
        in the object, which local invariant features alone cannot (parts of one object often
        share local shape). With one anchor it is the centred input (not invariant, as the
        non-equivariant backbone it serves).
        """
        centered = points - points.mean(dim=1, keepdim=True)
        if not self.selectors:
            return centered
        xyz, feats = levels[-1]
        w = self.selection_logits(len(levels) - 1, xyz, feats).mean(dim=1).softmax(dim=-1)
        frame = torch.einsum("ba,aij->bij", w, self.anchors.to(points))  # mix of R_a
        return centered @ frame

    def forward(
        self, points: torch.Tensor, levels: Sequence[tuple[torch.Tensor, torch.Tensor]]
    ) -> torch.Tensor:
        dims = [f.shape[-1] for _, f in levels]
        if dims != self.level_dims:
            raise ValueError(
                f"seg_head: configured level_dims {self.level_dims}, backbone gave {dims}"
            )
        u = [
            three_nn_interpolate(points, xyz, self.invariant_features(i, xyz, feats))
            for i, (xyz, feats) in enumerate(levels)
        ]
        if self.position_encoding:
            u.append(self.canonical_positions(points, levels))
        emb = self.embed(torch.cat(u, dim=-1))  # (B, N, E)
        # Standardise over the points of each cloud: the invariant features share a large
        # common component (post-activation), which otherwise puts every point in one slot
        # at initialisation; what segments a cloud is how its points differ.
        emb = F.instance_norm(emb.transpose(1, 2), eps=self.norm_eps).transpose(1, 2)
        slots = self.decoder(self.slots.expand(points.shape[0], -1, -1).to(emb), emb)
        f = F.normalize(self.point_proj(emb), dim=-1)
        s = F.normalize(self.slot_proj(slots), dim=-1)
        return (f @ s.transpose(1, 2) / self.temperature).softmax(dim=-1)
