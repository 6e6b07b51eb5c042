import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from multibody.geometry.rotations import (
    apply_rigid,
    axis_angle_to_matrix,
    compose_rigid,
    geodesic_angle,
    invert_rigid,
    matrix_to_quaternion,
    project_to_so3,
    quaternion_to_matrix,
    random_rotation,
)


def _reference_projection(m: np.ndarray) -> np.ndarray:
    """Slow per-matrix reference: closest rotation via numpy's SVD."""
    out = np.empty_like(m)
    for i, mat in enumerate(m):
        u, _, vt = np.linalg.svd(mat)
        d = np.sign(np.linalg.det(u @ vt))
        out[i] = u @ np.diag([1.0, 1.0, d]) @ vt
    return out


def test_project_to_so3_matches_reference_and_is_proper(rng):
    m = torch.randn(64, 3, 3, generator=rng, dtype=torch.float64)
    rot = project_to_so3(m)
    np.testing.assert_allclose(rot.numpy(), _reference_projection(m.numpy()), atol=1e-10)
    eye = torch.eye(3, dtype=torch.float64)
    assert torch.allclose(rot.transpose(-1, -2) @ rot, eye.expand_as(rot), atol=1e-10)
    assert torch.allclose(torch.det(rot), torch.ones(64, dtype=torch.float64), atol=1e-10)


def test_project_to_so3_keeps_rotations_and_dtype(rng):
    rot = random_rotation((10,), rng)
    out = project_to_so3(rot)
    assert out.dtype == torch.float32
    assert torch.allclose(out, rot, atol=1e-6)


def test_project_to_so3_fixes_a_reflection():
    refl = torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64))
    assert torch.det(project_to_so3(refl)) > 0


def test_project_to_so3_gradcheck_generic(rng):
    m = torch.randn(4, 3, 3, generator=rng, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(project_to_so3, (m,))


def test_project_to_so3_gradient_finite_for_repeated_singular_values():
    # torch's own SVD backward returns NaN here (1 / (s_i^2 - s_j^2) with s_i = s_j).
    m = torch.stack([torch.eye(3), 1e-3 * torch.eye(3), torch.zeros(3, 3)]).requires_grad_(True)
    rot = project_to_so3(m + 1e-7 * torch.eye(3))
    (rot * torch.randn(3, 3, 3)).sum().backward()
    assert torch.isfinite(m.grad).all()
    # At the identity with equal singular values, the analytic gradient is skew(G) / 2.
    g = torch.randn(3, 3, dtype=torch.float64)
    eye = torch.eye(3, dtype=torch.float64, requires_grad=True)
    (project_to_so3(eye) * g).sum().backward()
    assert torch.allclose(eye.grad, (g - g.T) / 2, atol=1e-12)


def test_quaternion_round_trip_and_scipy(rng):
    q = torch.randn(100, 4, generator=rng, dtype=torch.float64)
    rot = quaternion_to_matrix(q)
    q_np = q.numpy()
    ref = Rotation.from_quat(q_np[:, [1, 2, 3, 0]]).as_matrix()  # scipy is (x, y, z, w)
    np.testing.assert_allclose(rot.numpy(), ref, atol=1e-12)
    back = matrix_to_quaternion(rot)
    unit = q / q.norm(dim=-1, keepdim=True)
    unit = torch.where(unit[:, :1] < 0, -unit, unit)
    assert torch.allclose(back, unit, atol=1e-10)
    assert (back[:, 0] >= 0).all()


def test_matrix_to_quaternion_near_180_degrees():
    axes = torch.nn.functional.normalize(
        torch.tensor([[1.0, 2.0, 3.0], [0, 0, 1], [1, -1, 0]]), dim=-1
    )
    angles = torch.tensor([math.pi, math.pi - 1e-6, math.pi])[:, None]
    rot = axis_angle_to_matrix((axes * angles).double())
    assert torch.allclose(quaternion_to_matrix(matrix_to_quaternion(rot)), rot, atol=1e-10)


def test_axis_angle_matches_scipy_and_is_smooth_at_zero(rng):
    v = torch.randn(50, 3, generator=rng, dtype=torch.float64) * 2
    ref = Rotation.from_rotvec(v.numpy()).as_matrix()
    np.testing.assert_allclose(axis_angle_to_matrix(v).numpy(), ref, atol=1e-12)
    zero = torch.zeros(3, requires_grad=True)
    out = axis_angle_to_matrix(zero)
    assert torch.allclose(out, torch.eye(3))
    out[0, 1].backward()  # d R01 / d v at 0 = -e_z
    assert torch.allclose(zero.grad, torch.tensor([0.0, 0.0, -1.0]))


def test_geodesic_angle_exact_and_nan_free(rng):
    angles = torch.tensor([0.0, 1e-4, 0.5, 2.0, math.pi - 1e-4, math.pi], dtype=torch.float64)
    axis = torch.nn.functional.normalize(
        torch.randn(6, 3, generator=rng, dtype=torch.float64), dim=-1
    )
    base = random_rotation((6,), rng, dtype=torch.float64)
    other = base @ axis_angle_to_matrix(axis * angles[:, None])
    assert torch.allclose(geodesic_angle(base, other), angles, atol=1e-9)
    r = random_rotation((2,), rng).requires_grad_(True)
    geodesic_angle(r, r.detach()).sum().backward()
    assert torch.isfinite(r.grad).all()


def test_random_rotation_uniform_and_seeded():
    rot = random_rotation((4000,), torch.Generator().manual_seed(1), dtype=torch.float64)
    assert torch.allclose(torch.det(rot), torch.ones(4000, dtype=torch.float64), atol=1e-10)
    # Haar measure: the mean of any matrix entry is 0, and the angle has density
    # (1 - cos a) / pi, whose mean is pi / 2 + 2 / pi.
    assert rot.mean(0).abs().max() < 0.05
    mean_angle = geodesic_angle(torch.eye(3, dtype=torch.float64), rot).mean()
    assert abs(mean_angle - (math.pi / 2 + 2 / math.pi)) < 0.03
    again = random_rotation((4000,), torch.Generator().manual_seed(1), dtype=torch.float64)
    assert torch.equal(rot, again)


def test_apply_compose_invert(rng):
    pts = torch.randn(2, 7, 3, generator=rng)
    r1, r2 = random_rotation((2, 3), rng), random_rotation((2, 3), rng)
    t1, t2 = torch.randn(2, 3, 3, generator=rng), torch.randn(2, 3, 3, generator=rng)
    moved = apply_rigid(pts, r1, t1)
    assert moved.shape == (2, 3, 7, 3)
    ref = torch.stack(
        [torch.stack([pts[b] @ r1[b, s].T + t1[b, s] for s in range(3)]) for b in range(2)]
    )
    assert torch.allclose(moved, ref, atol=1e-6)
    rc, tc = compose_rigid(r2, t2, r1, t1)
    assert torch.allclose(apply_rigid(pts, rc, tc), apply_rigid(moved, r2, t2), atol=1e-5)
    ri, ti = invert_rigid(r1, t1)
    assert torch.allclose(apply_rigid(moved, ri, ti), pts[:, None].expand_as(moved), atol=1e-5)


@pytest.mark.parametrize(
    ("fn", "arg"),
    [
        (project_to_so3, torch.zeros(3, 4)),
        (quaternion_to_matrix, torch.zeros(3)),
        (axis_angle_to_matrix, torch.zeros(4)),
        (matrix_to_quaternion, torch.zeros(2, 2)),
    ],
)
def test_bad_shapes_raise(fn, arg):
    with pytest.raises(ValueError, match="expected"):
        fn(arg)


def test_apply_rigid_bad_shapes_raise():
    with pytest.raises(ValueError, match="apply_rigid"):
        apply_rigid(torch.zeros(1, 5, 3), torch.eye(3).expand(1, 2, 3, 3), torch.zeros(1, 3, 3))
