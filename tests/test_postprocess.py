"""Clean-ups of the soft slot masks before scoring: small slots absorbed by the others."""

import pytest
import torch
from hydra.utils import instantiate

from multibody.metrics import SegmentationMetrics
from multibody.models import absorb_small_slots
from tests.helpers import compose_config


def reference_absorb(points: torch.Tensor, masks: torch.Tensor, min_points: int) -> torch.Tensor:
    """One cloud, one point at a time."""
    labels = masks.argmax(-1)
    counts = [int((labels == s).sum()) for s in range(masks.shape[-1])]
    keep = torch.tensor([c >= min_points or c == max(counts) for c in counts])
    out = masks.clone()
    for i in range(len(points)):
        row = masks[i] * keep
        if row.sum() > 0:
            out[i] = row / row.sum()
    for i in range(len(points)):
        if (masks[i] * keep).sum() > 0:
            continue
        stays = [j for j in range(len(points)) if keep[labels[j]] and (masks[j] * keep).sum() > 0]
        nearest = min(stays, key=lambda j: float((points[i] - points[j]).norm()))
        out[i] = out[nearest]
    return out


def two_parts_and_a_sliver(soft: bool) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """40 points of part 1, 40 of part 2; 4 points of part 2 won by a third slot, more
    confident than the parts' slots (so that it ranks first)."""
    gen = torch.Generator().manual_seed(0)
    points = torch.cat([torch.rand(40, 3, generator=gen), torch.rand(40, 3, generator=gen) + 2])
    labels = torch.cat([torch.zeros(40), torch.ones(40)]).long()
    hard = labels.clone()
    hard[76:] = 2
    masks = torch.nn.functional.one_hot(hard, 3).float()
    if soft:
        masks = 0.4 * masks + 0.2
        # the sliver's points give part 2's slot the next probability
        masks[76:] = torch.tensor([0.0, 0.1, 0.9])
    return points, masks, labels + 1


@pytest.mark.parametrize("soft", [True, False])
def test_absorb_matches_the_point_by_point_reference(soft):
    points, masks, _ = two_parts_and_a_sliver(soft)
    out = absorb_small_slots(points[None], masks[None], min_points=5)
    torch.testing.assert_close(out[0], reference_absorb(points, masks, 5))
    assert set(out[0].argmax(-1)[76:].tolist()) == {1}, "the sliver joins part 2's slot"
    torch.testing.assert_close(out.sum(-1), torch.ones(1, 80))
    torch.testing.assert_close(absorb_small_slots(points[None], masks[None], 4), masks[None])


def test_absorbing_the_sliver_raises_ap():
    points, masks, gt = two_parts_and_a_sliver(soft=True)
    before, after = SegmentationMetrics(), SegmentationMetrics()
    before.update(masks[None], gt[None], ["a"])
    after.update(absorb_small_slots(points[None], masks[None], 5), gt[None], ["a"])
    assert float(after.compute()["AP"]) > float(before.compute()["AP"])


def test_the_largest_slot_always_stays():
    masks = torch.nn.functional.one_hot(torch.tensor([[0, 0, 1]]), 2).float()
    out = absorb_small_slots(torch.rand(1, 3, 3), masks, min_points=10)
    assert out[0].argmax(-1).tolist() == [0, 0, 0]


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="masks must be"):
        absorb_small_slots(torch.rand(1, 10, 3), torch.rand(1, 9, 4), 5)
    with pytest.raises(ValueError, match="min_points"):
        absorb_small_slots(torch.rand(1, 10, 3), torch.rand(1, 10, 4), 0)


@pytest.mark.parametrize(("model", "entry"), [("ours_unsup", "train"), ("dbscan", "eval")])
def test_absorb_config_reaches_the_module(model, entry, tmp_path):
    points, masks, _ = two_parts_and_a_sliver(soft=True)
    cfg = compose_config([f"model={model}", "postprocess=absorb_small"], tmp_path, entry)
    module = instantiate(cfg.model.module)
    out = module.mask_postprocess(points[None], masks[None])
    assert cfg.postprocess.min_points == 20  # the articulated data's min_segment_points
    assert set(out[0].argmax(-1).tolist()) == {0, 1}
