"""handedness_coordinates: rotation-invariant, reflection-odd, opposite on mirror twins."""

import pytest
import torch

from multibody.geometry.chirality import handedness_coordinates
from tests.test_models_heads import _random_rotation

MIRROR = torch.diag(torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64))


def _cloud(seed, n=200):
    # anisotropic, so that the moments define distinct axes
    gen = torch.Generator().manual_seed(seed)
    scale = torch.tensor([1.0, 0.6, 0.3], dtype=torch.float64)
    return torch.randn(2, n, 3, generator=gen, dtype=torch.float64).pow(3) * scale


def test_invariant_to_rotations_and_translations():
    points = _cloud(0)
    coords = handedness_coordinates(points)
    assert coords.shape == (2, 200, 2)
    assert coords.abs().mean() > 0.1  # not the zero fallback
    shift = torch.tensor([0.3, -2.0, 5.0], dtype=torch.float64)
    for seed in range(3):
        moved = points @ _random_rotation(seed).T + shift
        assert torch.allclose(handedness_coordinates(moved), coords, atol=1e-10)


def test_odd_under_reflection():
    points = _cloud(1)
    for seed in range(2):
        reflection = _random_rotation(seed) @ MIRROR
        assert torch.allclose(handedness_coordinates(points @ reflection.T),
                              -handedness_coordinates(points), atol=1e-10)


def test_mirror_twins_get_opposite_signs():
    # one half of an object and its mirror image across x = 0, shifted off the plane
    half = _cloud(2, n=100)[:1].abs() + torch.tensor([0.2, 0.0, 0.0], dtype=torch.float64)
    whole = torch.cat([half, half @ MIRROR], dim=1)  # point i and i + 100 are mirror twins
    coords = handedness_coordinates(whole)
    assert torch.allclose(coords[:, 100:], -coords[:, :100], atol=1e-10)
    # the axes are the mirror normal: the coordinate's sign tells the halves apart
    first = coords[0, :, 0]
    assert (first[:100].sign() == first[0].sign()).all() and first[0].abs() > 0.01


def test_centrally_symmetric_cloud_gives_zeros():
    points = _cloud(3, n=50)
    both = torch.cat([points, -points], dim=1)
    assert handedness_coordinates(both).abs().max() < 1e-12


def test_bad_shape_is_refused():
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        handedness_coordinates(torch.zeros(10, 3))


def test_two_mirror_planes_give_zeros_not_noise():
    # a cloud symmetric across x = 0 and y = 0: the moment vectors are parallel (along z)
    quarter = _cloud(4, n=60)[:1].abs()
    half = torch.cat([quarter, quarter * torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64)], 1)
    both = torch.cat([half, half * torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64)], 1)
    noisy = both + 1e-7 * torch.randn(both.shape, generator=torch.Generator().manual_seed(5),
                                      dtype=torch.float64)
    assert handedness_coordinates(noisy).abs().max() == 0


def test_autocast_leaves_the_coordinates_alone():
    points = _cloud(6).float()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        inside = handedness_coordinates(points)
    assert inside.dtype == torch.float32
    assert torch.allclose(inside, handedness_coordinates(points))
