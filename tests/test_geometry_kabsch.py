import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from multibody.geometry.kabsch import weighted_kabsch
from multibody.geometry.rotations import apply_rigid, geodesic_angle, random_rotation


def _rigid_pair(rng, b=2, s=3, n=40, dtype=torch.float32):
    src = torch.randn(b, n, 3, generator=rng, dtype=dtype)
    rot = random_rotation((b, s), rng, dtype=dtype)
    trans = torch.randn(b, s, 3, generator=rng, dtype=dtype)
    return src, rot, trans


def test_recovers_random_motions_exactly(rng):
    src, rot, trans = _rigid_pair(rng)
    dst = apply_rigid(src, rot, trans)  # (B, S, N, 3): one target cloud per part
    weights = torch.rand(2, 3, 40, generator=rng)
    r_est, t_est = weighted_kabsch(src[:, None].expand_as(dst), dst, weights)
    assert r_est.dtype == torch.float32
    assert torch.allclose(r_est, rot, atol=1e-5)
    assert torch.allclose(t_est, trans, atol=1e-5)


def test_segments_by_weights_with_shared_clouds(rng):
    # Two parts in one cloud, each moving differently; hard masks select them.
    src, rot, trans = _rigid_pair(rng, b=1, s=2, n=30)
    moved = apply_rigid(src, rot, trans)
    part = torch.arange(30) < 12
    dst = torch.where(part[None, :, None], moved[:, 0], moved[:, 1])
    weights = torch.stack([part, ~part]).float()[None]
    r_est, t_est = weighted_kabsch(src, dst, weights)
    assert torch.allclose(r_est, rot, atol=1e-5)
    assert torch.allclose(t_est, trans, atol=1e-5)


def test_matches_scipy_weighted_alignment_on_noisy_data(rng):
    src = torch.randn(1, 25, 3, generator=rng, dtype=torch.float64)
    dst = src @ random_rotation((), rng, dtype=torch.float64).T + 0.3 * torch.randn(
        1, 25, 3, generator=rng, dtype=torch.float64
    )
    w = torch.rand(1, 1, 25, generator=rng, dtype=torch.float64)
    r_est, t_est = weighted_kabsch(src, dst, w)
    wn = (w / w.sum()).numpy()[0, 0]
    cs, cd = (wn[:, None] * src[0].numpy()).sum(0), (wn[:, None] * dst[0].numpy()).sum(0)
    ref, _ = Rotation.align_vectors(dst[0].numpy() - cd, src[0].numpy() - cs, weights=wn)
    np.testing.assert_allclose(r_est[0, 0].numpy(), ref.as_matrix(), atol=1e-6)
    np.testing.assert_allclose(t_est[0, 0].numpy(), cd - ref.as_matrix() @ cs, atol=1e-6)


def test_error_grows_smoothly_with_noise(rng):
    src, rot, trans = _rigid_pair(rng, b=8, s=1, n=200, dtype=torch.float64)
    clean = apply_rigid(src, rot, trans)[:, 0]
    noise = torch.randn(clean.shape, generator=rng, dtype=torch.float64)
    weights = torch.ones(8, 1, 200, dtype=torch.float64)
    errors = []
    for sigma in (0.0, 0.01, 0.03, 0.1, 0.3):
        r_est, _ = weighted_kabsch(src, clean + sigma * noise, weights)
        errors.append(geodesic_angle(r_est, rot).mean().item())
    assert errors[0] < 1e-7
    assert all(a < b for a, b in zip(errors, errors[1:], strict=False))
    # Roughly linear in the noise: error / sigma stays within a small factor.
    ratios = np.array(errors[1:]) / np.array([0.01, 0.03, 0.1, 0.3])
    assert ratios.max() / ratios.min() < 3
    assert errors[-1] < 0.2


def test_reflection_safe(rng):
    # dst is a mirror image of src: the best orthogonal map is a reflection, Kabsch must not
    # return it.
    src = torch.randn(1, 20, 3, generator=rng)
    dst = src * torch.tensor([1.0, 1.0, -1.0])
    r_est, _ = weighted_kabsch(src, dst, torch.ones(1, 1, 20))
    assert torch.allclose(torch.det(r_est), torch.ones(1, 1), atol=1e-5)


def _degenerate_cases():
    n = 6
    line = torch.linspace(-1, 1, n)[:, None] * torch.tensor([1.0, 2.0, -0.5])
    plane = torch.randn(n, 3, generator=torch.Generator().manual_seed(3)) * torch.tensor(
        [1.0, 1.0, 0.0]
    )
    src = torch.stack([line, line, plane, plane])[:, None].expand(4, 4, n, 3)
    one_point = torch.zeros(4, n)
    one_point[:, 2] = 1.0
    weights = torch.stack(
        [
            torch.zeros(4, n),
            one_point,
            torch.ones(4, n),
            torch.rand(4, n, generator=torch.Generator().manual_seed(4)),
        ],
        dim=1,
    )  # parts: empty, single point, collinear/coplanar uniform, collinear/coplanar random
    return src.clone(), weights


def test_degenerate_parts_are_finite_and_sensible():
    src, weights = _degenerate_cases()
    shift = torch.tensor([0.1, -0.2, 0.3])
    dst = src + shift
    r_est, t_est = weighted_kabsch(src, dst, weights)
    assert torch.isfinite(r_est).all() and torch.isfinite(t_est).all()
    eye = torch.eye(3).expand_as(r_est)
    # A pure translation of a degenerate part is still recovered (identity rotation).
    assert torch.allclose(r_est[:, 1:], eye[:, 1:], atol=1e-4)
    assert torch.allclose(t_est[:, 1:], shift.expand(4, 3, 3), atol=1e-4)
    # Empty parts: identity and zero translation.
    assert torch.equal(r_est[:, 0], eye[:, 0])
    assert torch.equal(t_est[:, 0], torch.zeros(4, 3))


def test_degenerate_parts_have_finite_gradients(rng):
    src, weights = _degenerate_cases()
    src = src.requires_grad_(True)
    weights = weights.requires_grad_(True)
    dst = (src @ random_rotation((), rng).T + 0.1).detach().requires_grad_(True)
    r_est, t_est = weighted_kabsch(src, dst, weights)
    (r_est.sum() + (r_est * torch.randn(r_est.shape, generator=rng)).sum() + t_est.sum()).backward()
    for g in (src.grad, dst.grad, weights.grad):
        assert torch.isfinite(g).all()
    assert torch.equal(weights.grad[:, 0], torch.zeros(4, 6))  # empty parts: no gradient


def test_gradcheck_generic(rng):
    src = torch.randn(1, 10, 3, generator=rng, dtype=torch.float64, requires_grad=True)
    dst = torch.randn(1, 10, 3, generator=rng, dtype=torch.float64, requires_grad=True)
    w = torch.rand(1, 2, 10, generator=rng, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda a, b, c: weighted_kabsch(a, b, c), (src, dst, w))


def test_huge_coordinates(rng):
    src, rot, trans = _rigid_pair(rng, b=1, s=1, n=50)
    offset = torch.tensor([3e4, -2e4, 1e4])
    far = src + offset
    dst = apply_rigid(far, rot, trans)[:, 0]
    r_est, _ = weighted_kabsch(far, dst, torch.ones(1, 1, 50))
    # float32 coordinates near 3e4 carry ~2e-3 absolute error; the rotation stays accurate.
    assert geodesic_angle(r_est, rot).max() < 1e-3


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="weights must be"):
        weighted_kabsch(torch.zeros(1, 5, 3), torch.zeros(1, 5, 3), torch.ones(1, 5))
    with pytest.raises(ValueError, match="to match"):
        weighted_kabsch(torch.zeros(1, 5, 3), torch.zeros(1, 5, 3), torch.ones(1, 2, 4))
    with pytest.raises(ValueError, match="differ"):
        weighted_kabsch(torch.zeros(1, 5, 3), torch.zeros(1, 4, 3), torch.ones(1, 2, 5))
