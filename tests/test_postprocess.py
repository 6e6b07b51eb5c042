"""Clean-ups of the soft slot masks before scoring: the masks restricted to the large slots."""

import pytest
import torch
from hydra.utils import instantiate

from multibody.geometry import sampling
from multibody.metrics import SegmentationMetrics
from multibody.models import restrict_to_large_slots, source_slots
from tests.helpers import compose_config


def reference_restrict(points: torch.Tensor, masks: torch.Tensor, min_points: int) -> torch.Tensor:
    """One cloud, one point at a time."""
    labels = masks.argmax(-1)
    counts = [int((labels == s).sum()) for s in range(masks.shape[-1])]
    large = torch.tensor([c >= min_points or c == max(counts) for c in counts])
    out = masks.clone()
    for i in range(len(points)):
        row = masks[i] * large
        if row.sum() > 0:
            out[i] = row / row.sum()
        else:
            staying = [j for j in range(len(points)) if large[labels[j]]]
            nearest = min(staying, key=lambda j: float((points[i] - points[j]).norm()))
            out[i] = masks[nearest] * large / (masks[nearest] * large).sum()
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
def test_restrict_matches_the_point_by_point_reference(soft):
    points, masks, _ = two_parts_and_a_sliver(soft)
    out = restrict_to_large_slots(points[None], masks[None], min_points=5)
    torch.testing.assert_close(out[0], reference_restrict(points, masks, 5))
    assert set(out[0].argmax(-1)[76:].tolist()) == {1}, "the sliver joins part 2's slot"
    torch.testing.assert_close(out.sum(-1), torch.ones(1, 80))
    torch.testing.assert_close(restrict_to_large_slots(points[None], masks[None], 4), masks[None])


@pytest.mark.parametrize("chunk_bytes", [100, 1 << 24])  # one row per chunk, or one chunk
def test_clouds_of_a_batch_are_restricted_each_on_its_own(chunk_bytes, monkeypatch):
    monkeypatch.setattr(sampling, "CHUNK_BYTES", chunk_bytes)
    soft_points, soft, _ = two_parts_and_a_sliver(soft=True)
    hard_points, hard, _ = two_parts_and_a_sliver(soft=False)
    clean = torch.softmax(torch.randn(80, 3, generator=torch.Generator().manual_seed(1)), -1)
    half = torch.arange(80) >= 40
    clean[:, 0] += 2.0 * ~half  # two big slots, and a third one that wins no point
    clean[:, 1] += 2.0 * half
    clean = clean / clean.sum(-1, keepdim=True)
    # each cloud elsewhere, so that distances taken across clouds would show
    points = torch.stack([soft_points, hard_points.flip(0) + 5.0, -soft_points])
    hard = hard.flip(0)
    masks = torch.stack([soft, hard, clean])
    out = restrict_to_large_slots(points, masks, min_points=5)
    for b in range(3):
        torch.testing.assert_close(out[b], reference_restrict(points[b], masks[b], 5))
    # the slot that wins no point loses its mass; no point changes its slot
    assert torch.all(out[2, :, 2] == 0) and torch.equal(out[2].argmax(-1), clean.argmax(-1))
    assert torch.all(out[2, :, :2] > clean[:, :2])


def test_restricting_away_the_sliver_raises_ap():
    points, masks, gt = two_parts_and_a_sliver(soft=True)
    before, after = SegmentationMetrics(), SegmentationMetrics()
    before.update(masks[None], gt[None], ["a"])
    after.update(restrict_to_large_slots(points[None], masks[None], 5), gt[None], ["a"])
    assert float(after.compute()["AP"]) > float(before.compute()["AP"])


def test_the_largest_slot_always_stays():
    masks = torch.nn.functional.one_hot(torch.tensor([[0, 0, 1]]), 2).float()
    out = restrict_to_large_slots(torch.rand(1, 3, 3), masks, min_points=10)
    torch.testing.assert_close(out, torch.tensor([[[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]]))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="masks must be"):
        restrict_to_large_slots(torch.rand(1, 10, 3), torch.rand(1, 9, 4), 5)
    with pytest.raises(ValueError, match="min_points"):
        restrict_to_large_slots(torch.rand(1, 10, 3), torch.rand(1, 10, 4), 0)


@pytest.mark.parametrize(("model", "entry"), [("ours_unsup", "train"), ("dbscan", "eval")])
def test_large_slots_config_reaches_the_module(model, entry, tmp_path):
    points, masks, _ = two_parts_and_a_sliver(soft=True)
    cfg = compose_config([f"model={model}", "postprocess=large_slots"], tmp_path, entry)
    module = instantiate(cfg.model.module)
    out = module.mask_postprocess(points[None], masks[None])
    assert cfg.postprocess.min_points == 20  # the articulated data's min_segment_points
    assert set(out[0].argmax(-1).tolist()) == {0, 1}


def test_source_slots_names_each_column_s_slot():
    masks = torch.nn.functional.one_hot(torch.tensor([[0, 0, 1, 1, 0, 0]]), 2).float()
    # slot 0's last two points split off into column 2; column 3 is padding (no points)
    parts = torch.cat([masks, torch.zeros(1, 6, 2)], dim=-1)
    parts[0, 4:, 0], parts[0, 4:, 2] = 0.0, 1e-3
    assert source_slots(masks, parts).tolist() == [[0, 1, 0, -1]]
    assert source_slots(masks, masks).tolist() == [[0, 1]]  # restrict_to_large_slots' case


def test_source_slots_refuses_a_column_across_slots():
    masks = torch.nn.functional.one_hot(torch.tensor([[0, 0, 1, 1]]), 2).float()
    parts = torch.cat([torch.zeros(1, 4, 2), torch.ones(1, 4, 1)], dim=-1)
    with pytest.raises(ValueError, match="appended column 2 of cloud 0 holds points of slots 0 "
                                         "and 1"):
        source_slots(masks, parts)
    with pytest.raises(ValueError, match=r"must be \(B, N, S' >= S\)"):
        source_slots(masks, masks[..., :1])
