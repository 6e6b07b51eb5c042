"""OGC's smoothness term against a per-point loop reference."""

import torch

from multibody.training.losses import SmoothnessConfig, neighbour_smoothness


def slow_neighbour_smoothness(points, masks, k, radius):
    total, count = 0.0, 0
    for b in range(points.shape[0]):
        d = torch.cdist(points[b], points[b])
        for i in range(points.shape[1]):
            order = torch.argsort(d[i])[1 : k + 1]  # skip the point itself
            for j in order:
                other = masks[b, j] if d[i, j] <= radius else masks[b, i]
                total += float((other - masks[b, i]).abs().sum())
                count += 1
    return total / count


def test_neighbour_smoothness_matches_loop_reference() -> None:
    gen = torch.Generator().manual_seed(0)
    points = torch.rand(2, 40, 3, generator=gen, dtype=torch.float64)
    masks = torch.rand(2, 40, 5, generator=gen, dtype=torch.float64).softmax(-1)
    for k, radius in ((4, 0.25), (8, 10.0), (6, 0.0)):
        fast = neighbour_smoothness(points, masks, k, radius)
        slow = slow_neighbour_smoothness(points, masks, k, radius)
        assert abs(float(fast) - slow) < 1e-12


def test_neighbour_smoothness_is_zero_for_constant_masks_and_positive_otherwise() -> None:
    points = torch.rand(1, 30, 3, generator=torch.Generator().manual_seed(1))
    constant = torch.full((1, 30, 4), 0.25)
    assert float(neighbour_smoothness(points, constant, 8, 1.0)) == 0.0
    split = torch.zeros(1, 30, 4)
    split[0, :15, 0] = split[0, 15:, 1] = 1.0
    assert float(neighbour_smoothness(points, split, 8, 1.0)) > 0.0


def test_smoothness_config_equals_the_sum_of_its_two_terms() -> None:
    gen = torch.Generator().manual_seed(2)
    points = torch.rand(2, 50, 3, generator=gen, dtype=torch.float64)
    masks = torch.rand(2, 50, 4, generator=gen, dtype=torch.float64).softmax(-1)
    cfg = SmoothnessConfig(knn=5, knn_radius=0.2, knn_weight=3.0, ball=9, ball_radius=0.3,
                           ball_weight=0.5)  # fmt: skip
    expected = 3.0 * neighbour_smoothness(points, masks, 5, 0.2) + 0.5 * neighbour_smoothness(
        points, masks, 9, 0.3
    )
    assert torch.allclose(cfg(points, masks), expected, atol=1e-12)
