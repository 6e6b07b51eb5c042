"""Inference at any resolution and scale for a network trained at one point count and scale.

The network runs on a farthest-point sample of each cloud (``num_points``, the count it was
trained with), in its training scale; its per-point outputs go back to every input point by
nearest neighbour, and its part motions back to the input's units. A 100,000-point pair then
costs the sample's forward pass plus terms linear in the input size (:func:`sample_indices`,
:func:`nearest_sample`).

The scale is normalised by the RMS distance of frame 1's sample from its centroid, a
measure that rotations do not change (unlike a bounding box's) and that the training data
records as ``dataset.scale.rms_radius``. Both frames are shifted by one common centre, so the
motion between them keeps its meaning: a model-space motion ``q = R p + t`` is
``q = R x + c - R c + f t`` in input units (:meth:`Normalisation.motion_to_input`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from multibody.geometry.sampling import farthest_point_sampling, gather_points, nearest_index


def sample_indices(points: torch.Tensor, num_points: int | None) -> torch.Tensor:
    """Which points the network sees: all of them when there are at most ``num_points`` (or
    ``num_points`` is None), else a farthest point sample of ``num_points``.

    points: (B, N, 3) -> (B, min(N, num_points)) long, ascending, so that the sample keeps the
    input's order and ``points[idx]`` is a cloud in its own right.
    """
    b, n = points.shape[:2]
    if num_points is None or n <= num_points:
        return torch.arange(n, device=points.device).expand(b, n)
    return farthest_point_sampling(points, num_points).sort(dim=1).values


def nearest_sample(points: torch.Tensor, sample: torch.Tensor) -> torch.Tensor:
    """The sampled point nearest to every input point, whose outputs that point takes.

    points: (B, N, 3), sample: (B, M, 3) -> (B, N) long into the sample; a sampled point maps
    to itself (distance zero; duplicates of it to the same coordinates).
    """
    if points.shape == sample.shape and torch.equal(points, sample):
        return torch.arange(points.shape[1], device=points.device).expand(points.shape[:2])
    return nearest_index(points, sample)


def carry_back(values: torch.Tensor, nearest: torch.Tensor) -> torch.Tensor:
    """Per-point values of the sample for every input point: values (B, M, *F), nearest (B, N)
    from :func:`nearest_sample` -> (B, N, *F)."""
    return gather_points(values, nearest)


@dataclass(frozen=True)
class Normalisation:
    """The map ``x -> (x - centre) / factor`` from input units to the network's.

    centre: (B, 1, 3), factor: (B, 1, 1) input units per model unit.
    """

    centre: torch.Tensor
    factor: torch.Tensor

    @classmethod
    def identity(cls, points: torch.Tensor) -> Normalisation:
        """No change, for points (B, N, 3)."""
        b = points.shape[0]
        return cls(points.new_zeros(b, 1, 3), points.new_ones(b, 1, 1))

    @classmethod
    def fit(cls, pc1: torch.Tensor, pc2: torch.Tensor, rms_radius: float) -> Normalisation:
        """Centre both frames on the mean of their centroids and scale frame 1's RMS radius
        to ``rms_radius`` (module docstring). pc1: (B, N, 3), pc2: (B, M, 3)."""
        if not rms_radius > 0:
            raise ValueError(f"Normalisation: rms_radius must be > 0, got {rms_radius}")
        centroid1 = pc1.mean(dim=1, keepdim=True)
        centre = (centroid1 + pc2.mean(dim=1, keepdim=True)) / 2
        spread = (pc1 - centroid1).square().sum(-1).mean(dim=1).sqrt()  # (B,)
        tiny = torch.finfo(pc1.dtype).eps
        if bool((spread <= tiny).any()):
            raise ValueError("Normalisation: frame 1 has all its points at one position, so it "
                             "has no scale to normalise")
        return cls(centre, (spread / rms_radius).view(-1, 1, 1))

    def points_to_model(self, points: torch.Tensor) -> torch.Tensor:
        """points: (B, N, 3) in input units -> model units."""
        return (points - self.centre) / self.factor

    def vectors_to_model(self, vectors: torch.Tensor) -> torch.Tensor:
        """Displacements (a flow) (B, N, 3) in input units -> model units (no shift)."""
        return vectors / self.factor

    def vectors_to_input(self, vectors: torch.Tensor) -> torch.Tensor:
        """Displacements (B, N, 3) in model units -> input units."""
        return vectors * self.factor

    def motion_to_input(
        self, rot: torch.Tensor, trans: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Model-space motions rot (B, S, 3, 3), trans (B, S, 3) -> the same motions of the
        input's points: rot unchanged, trans ``c - R c + f t``."""
        centre = self.centre[:, 0]  # (B, 3)
        turned = torch.einsum("bsij,bj->bsi", rot, centre)
        return rot, centre[:, None] - turned + self.factor * trans
