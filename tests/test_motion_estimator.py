"""multibody.motion: robust Kabsch, slot matching, object-aware ICP and the estimator."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

import multibody.geometry.sampling as sampling
from multibody.geometry.rotations import apply_rigid, axis_angle_to_matrix, geodesic_angle
from multibody.motion import (
    PartMotionEstimator,
    align_slots,
    carry_masks,
    match_slots,
    object_aware_icp,
    part_correspondences,
    permute_slots,
    robust_kabsch,
)


def two_part_pair(gen: torch.Generator, n: int = 60, b: int = 2):
    """Two parts 3 units apart moving differently; frame 2 holds the moved points shuffled.
    -> pc1, pc2 (B, N, 3), flow (B, N, 3), labels1, labels2 (B, N) in {0, 1}, rot, trans."""
    pc1 = torch.rand(b, n, 3, generator=gen, dtype=torch.float64)
    labels1 = (torch.arange(n) >= n // 2).long().expand(b, n)
    pc1 = pc1 + 3.0 * labels1[..., None]
    # rotations of up to about 35 degrees, as between two frames: the moved parts stay apart
    rot = axis_angle_to_matrix(0.35 * torch.randn(b, 2, 3, generator=gen, dtype=torch.float64))
    trans = 0.1 * torch.randn(b, 2, 3, generator=gen, dtype=torch.float64)
    moved = apply_rigid(pc1, rot, trans)  # (B, 2, N, 3)
    target = torch.where(labels1[..., None] == 1, moved[:, 1], moved[:, 0])
    order = torch.stack([torch.randperm(n, generator=gen) for _ in range(b)])
    pc2 = target.gather(1, order[..., None].expand(-1, -1, 3))
    labels2 = labels1.gather(1, order)
    return pc1, pc2, target - pc1, labels1, labels2, rot, trans


def one_hot(labels: torch.Tensor, slots: int) -> torch.Tensor:
    return torch.nn.functional.one_hot(labels, slots).double()


@pytest.fixture
def gen() -> torch.Generator:
    return torch.Generator().manual_seed(3)


def test_robust_kabsch_recovers_exact_motions_and_resists_outliers(gen):
    pc1, _, flow, labels, _, rot, trans = two_part_pair(gen)
    masks = one_hot(labels, 3)  # slot 2 empty
    r, t = robust_kabsch(pc1, pc1 + flow, masks)
    # to the Kabsch ridge (1e-8 length^2) times the distance to the origin
    torch.testing.assert_close(r[:, :2], rot, atol=1e-6, rtol=0)
    torch.testing.assert_close(t[:, :2], trans, atol=1e-6, rtol=0)
    assert torch.equal(r[:, 2], torch.eye(3, dtype=r.dtype).expand(2, 3, 3))
    # a fifth of the points with gross flow errors: the reweighting discounts them
    bad = torch.rand(pc1.shape[:2], generator=gen) < 0.2
    noisy = flow + bad[..., None] * torch.randn(flow.shape, generator=gen, dtype=flow.dtype)
    plain = robust_kabsch(pc1, pc1 + noisy, masks, iters=0)[0][:, :2]
    robust = robust_kabsch(pc1, pc1 + noisy, masks, iters=10)[0][:, :2]
    assert geodesic_angle(robust, rot).max() < 0.2 * geodesic_angle(plain, rot).max()


def test_match_slots_recovers_a_permutation(gen):
    labels = torch.randint(0, 5, (3, 200), generator=gen)
    masks = one_hot(labels, 5)
    perm = torch.stack([torch.randperm(5, generator=gen) for _ in range(3)])
    shuffled = permute_slots(masks, perm)  # slot s of shuffled = slot perm[s] of masks
    found = match_slots(masks, shuffled)
    assert torch.equal(permute_slots(shuffled, found), masks)


def test_carried_masks_follow_the_flow_and_align_the_slots(gen):
    pc1, pc2, flow, labels1, labels2, _, _ = two_part_pair(gen)
    masks1 = one_hot(labels1, 3)
    assert torch.equal(carry_masks(pc1, pc2, masks1, flow), one_hot(labels2, 3))
    swapped = one_hot(1 - labels2, 3)  # frame 2 labels its parts the other way round
    assert torch.equal(align_slots(pc1, pc2, masks1, swapped, flow), one_hot(labels2, 3))


def test_chunked_correspondences_equal_unchunked(gen, monkeypatch):
    pc1, pc2, flow, labels1, labels2, _, _ = two_part_pair(gen, n=50)
    masks1 = torch.softmax(torch.randn(2, 50, 4, generator=gen, dtype=torch.float64), -1)
    masks2 = one_hot(labels2, 4)
    moved = pc1 + flow + 0.05 * torch.randn(pc1.shape, generator=gen, dtype=pc1.dtype)
    whole = part_correspondences(moved, pc2, masks1, masks2, 0.05)
    monkeypatch.setattr(sampling, "CHUNK_BYTES", 2 * 50 * 8 * 4 * 3)  # 3 rows a chunk
    torch.testing.assert_close(part_correspondences(moved, pc2, masks1, masks2, 0.05), whole)


@pytest.mark.parametrize("method", ["kabsch", "icp", "oa_icp"])
@pytest.mark.parametrize("reassign", [True, False])
def test_estimator_recovers_exact_motions_from_exact_flow_and_masks(gen, method, reassign):
    pc1, pc2, flow, labels1, labels2, rot, trans = two_part_pair(gen)
    estimator = PartMotionEstimator(method=method, reassign=reassign, temperature=1e-3,
                                    icp_iters=3)
    # frame 2's slots in another order than frame 1's, and an empty third slot
    out = estimator(pc1, pc2, flow, one_hot(labels1, 3), one_hot(1 - labels2, 3))
    torch.testing.assert_close(out["rot"][:, :2], rot, atol=1e-6, rtol=0)
    torch.testing.assert_close(out["trans"][:, :2], trans, atol=1e-6, rtol=0)
    torch.testing.assert_close(out["flow"], flow, atol=1e-6, rtol=0)


def test_icp_pulls_a_noisy_flow_onto_frame_2(gen):
    pc1, pc2, flow, labels1, labels2, rot, _ = two_part_pair(gen, n=200)
    noisy = flow + 0.05 * torch.randn(flow.shape, generator=gen, dtype=flow.dtype)
    refined, r, _ = object_aware_icp(pc1, pc2, noisy, one_hot(labels1, 2), one_hot(labels2, 2))
    assert (refined - flow).norm(dim=-1).mean() < 0.2 * (noisy - flow).norm(dim=-1).mean()
    assert geodesic_angle(r, rot).max() < 0.05


def test_reassignment_moves_mislabelled_points_with_their_part_and_keeps_unexplained_flow(gen):
    # three blocks side by side along x, each moving rigidly: part 0 in slot 0, part 1 in
    # slot 1 except a band next to part 0, and a block that no slot holds, also in slot 0
    block = torch.tensor([0] * 100 + [1] * 100 + [2] * 30)[None]
    pc1 = torch.rand(1, 230, 3, generator=gen, dtype=torch.float64)
    pc1 = pc1 + torch.stack([block - (block == 2) * 5.0, 0 * block, 0 * block], -1)
    rot = axis_angle_to_matrix(torch.tensor([[[0.0, 0.2, 0.0], [0.0, 0.0, -0.3],
                                              [0.3, 0.0, 0.0]]], dtype=torch.float64))
    trans = torch.tensor([[[0.05, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 1.0]]],
                         dtype=torch.float64)
    moved = apply_rigid(pc1, rot, trans)  # (1, 3, 230, 3): every point by every motion
    flow = moved[0, block[0], torch.arange(230)][None] - pc1
    band = (block == 1) & (pc1[..., 0] < 1.2)
    labels = torch.where(band | (block == 2), 0, block)
    masks = one_hot(labels, 2)
    plain = PartMotionEstimator(method="kabsch", reassign=False)(pc1, pc1 + flow, flow, masks,
                                                                 masks)
    out = PartMotionEstimator(method="kabsch")(pc1, pc1 + flow, flow, masks, masks)
    assert (plain["flow"] - flow)[band].norm(dim=-1).mean() > 0.05
    # the Cauchy weights leave the outliers a little say: slot 0's motion is off by ~1e-3
    torch.testing.assert_close(out["flow"], flow, atol=5e-3, rtol=0)
    torch.testing.assert_close(out["rot"], rot[:, :2], atol=5e-3, rtol=0)
    assert torch.equal(out["flow"][block == 2], flow[block == 2])  # kept: no slot moves so


@pytest.mark.parametrize("method", ["kabsch", "icp", "oa_icp"])
def test_degenerate_parts_give_finite_motions(method):
    # slot 0: a line of points, slot 1: one point, slot 2: empty, slot 3: a plane
    line = torch.stack([torch.linspace(0, 1, 10), torch.zeros(10), torch.zeros(10)], -1)
    point = torch.tensor([[5.0, 5.0, 5.0]])
    plane = torch.stack([torch.rand(10), torch.rand(10), torch.zeros(10)], -1) + 10
    pc1 = torch.cat([line, point, plane])[None].double()
    labels = torch.tensor([0] * 10 + [1] + [3] * 10)[None]
    flow = torch.full_like(pc1, 0.01)
    masks = one_hot(labels, 4)
    out = PartMotionEstimator(method=method)(pc1, pc1 + flow, flow, masks, masks)
    for value in out.values():
        assert torch.isfinite(value).all()
    torch.testing.assert_close(out["flow"], flow)


def test_bad_estimator_settings_and_shapes_are_refused():
    with pytest.raises(ValueError, match="method"):
        PartMotionEstimator(method="ransac")
    with pytest.raises(ValueError, match="fallback_residual"):
        PartMotionEstimator(fallback_residual=0)
    with pytest.raises(ValueError, match="masks2"):
        PartMotionEstimator()(torch.rand(1, 5, 3), torch.rand(1, 6, 3), torch.rand(1, 5, 3),
                              torch.rand(1, 5, 2), torch.rand(1, 5, 2))


def test_code_defaults_equal_the_default_config():
    config = OmegaConf.load(Path(__file__).parents[1] / "conf" / "motion" / "icp.yaml")
    defaults = {name: p.default
                for name, p in inspect.signature(PartMotionEstimator).parameters.items()}
    assert defaults == {k: v for k, v in config.items() if k != "_target_"}
