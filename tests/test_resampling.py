"""``multibody.resampling``: the sample the network sees, outputs carried back, the scale map."""

import numpy as np
import pytest
import torch

from multibody.geometry.rotations import random_rotation
from multibody.geometry.sampling import farthest_point_sampling
from multibody.resampling import Normalisation, carry_back, nearest_sample, sample_indices


def test_sample_is_farthest_point_sample_in_input_order():
    points = torch.randn(2, 50, 3, generator=torch.Generator().manual_seed(0))
    idx = sample_indices(points, 12)
    expected = farthest_point_sampling(points, 12).sort(dim=1).values
    torch.testing.assert_close(idx, expected)
    assert bool((idx.diff(dim=1) > 0).all())
    torch.testing.assert_close(sample_indices(points, 50), torch.arange(50).expand(2, 50))
    torch.testing.assert_close(sample_indices(points, None), torch.arange(50).expand(2, 50))


def test_carried_values_are_those_of_the_nearest_sampled_point():
    gen = torch.Generator().manual_seed(1)
    points = torch.randn(2, 40, 3, generator=gen)
    idx = sample_indices(points, 9)
    sample = torch.stack([points[b, idx[b]] for b in range(2)])
    values = torch.randn(2, 9, 4, generator=gen)
    carried = carry_back(values, nearest_sample(points, sample))
    for b in range(2):  # slow reference: one point at a time
        for i in range(40):
            j = int(np.argmin([(points[b, i] - q).norm() for q in sample[b]]))
            torch.testing.assert_close(carried[b, i], values[b, j])
    torch.testing.assert_close(carried.gather(1, idx[..., None].expand(-1, -1, 4)), values)


@pytest.mark.parametrize("rms_radius", [0.3, 2.0])
def test_normalisation_round_trips_motions(rms_radius):
    """A motion fitted in model units moves the input points as it moves the model points."""
    gen = torch.Generator().manual_seed(2)
    pc1 = 40.0 * torch.randn(3, 30, 3, generator=gen, dtype=torch.float64) + 100.0
    rot = random_rotation((3, 1), generator=gen, dtype=torch.float64)  # (B, 1, 3, 3)
    trans = 25.0 * torch.randn(3, 1, 3, generator=gen, dtype=torch.float64)
    pc2 = torch.einsum("bsij,bnj->bni", rot, pc1) + trans
    norm = Normalisation.fit(pc1, pc2, rms_radius)
    m1, m2 = norm.points_to_model(pc1), norm.points_to_model(pc2)
    spread = (m1 - m1.mean(1, keepdim=True)).square().sum(-1).mean(1).sqrt()
    torch.testing.assert_close(spread, torch.full((3,), rms_radius, dtype=torch.float64))
    model_trans = (m2 - torch.einsum("bsij,bnj->bni", rot, m1)).mean(1, keepdim=True)
    back_rot, back_trans = norm.motion_to_input(rot, model_trans)
    torch.testing.assert_close(back_rot, rot)
    torch.testing.assert_close(back_trans, trans)
    flow = pc2 - pc1
    torch.testing.assert_close(norm.vectors_to_input(norm.vectors_to_model(flow)), flow)
    torch.testing.assert_close(norm.vectors_to_model(flow), m2 - m1)
    identity = Normalisation.identity(pc1)
    torch.testing.assert_close(identity.points_to_model(pc1), pc1)


def test_a_cloud_without_extent_is_refused():
    still = torch.ones(1, 10, 3)
    with pytest.raises(ValueError, match="no scale"):
        Normalisation.fit(still, still, 0.3)
    with pytest.raises(ValueError, match="rms_radius must be > 0"):
        Normalisation.fit(torch.randn(1, 10, 3), torch.randn(1, 10, 3), 0.0)
