"""Connected components of labelled points and the split of disconnected slots."""

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from multibody.geometry import radius_connected_components, sampling, split_disconnected_slots
from multibody.geometry.rotations import random_rotation
from multibody.metrics import SegmentationMetrics
from tests.helpers import compose_config


def reference_components(points: np.ndarray, labels: np.ndarray, radius: float) -> np.ndarray:
    """scipy's components of the same graph, renamed to the smallest index of each."""
    dist = np.linalg.norm(points[:, None] - points[None], axis=-1)
    adjacent = (dist < radius) & (labels[:, None] == labels[None])
    _, comp = connected_components(csr_matrix(adjacent), directed=False)
    first = {c: int(np.flatnonzero(comp == c)[0]) for c in np.unique(comp)}
    return np.array([first[c] for c in comp])


@pytest.mark.parametrize("chunk_bytes", [1000, 1 << 24])  # many row chunks, or one
@pytest.mark.parametrize("radius", [0.05, 0.15, 0.4])
def test_components_match_scipy(radius, chunk_bytes, monkeypatch):
    monkeypatch.setattr(sampling, "CHUNK_BYTES", chunk_bytes)
    gen = torch.Generator().manual_seed(0)
    points = torch.rand(3, 200, 3, generator=gen)
    labels = torch.randint(0, 4, (3, 200), generator=gen)
    comp = radius_connected_components(points, labels, radius)
    for b in range(3):
        want = reference_components(points[b].numpy(), labels[b].numpy(), radius)
        np.testing.assert_array_equal(comp[b].numpy(), want)


def test_long_chain_is_one_component():
    # a chain visited in an order that defeats a single propagation sweep
    order = torch.randperm(300, generator=torch.Generator().manual_seed(1))
    points = torch.zeros(1, 300, 3)
    points[0, order, 0] = torch.arange(300, dtype=torch.float32) * 0.01
    comp = radius_connected_components(points, torch.zeros(1, 300, dtype=torch.long), 0.015)
    assert torch.all(comp == 0)


def twin_cloud() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A body (slot 0) between two far-apart twins that share slot 1, plus a 3-point stray
    piece of slot 1 inside the body. -> points (1, N, 3), masks (1, N, 3), part labels."""
    gen = torch.Generator().manual_seed(2)
    body = torch.rand(60, 3, generator=gen) * torch.tensor([0.4, 0.1, 0.1])
    left = torch.rand(30, 3, generator=gen) * 0.1 + torch.tensor([-0.5, 0.0, 0.0])
    right = torch.rand(30, 3, generator=gen) * 0.1 + torch.tensor([0.8, 0.0, 0.0])
    points = torch.cat([body, left, right])[None]
    parts = torch.cat([torch.zeros(60), torch.ones(30), 2 * torch.ones(30)]).long()
    slot = torch.where(parts == 0, 0, 1)
    slot[:3] = 1  # stray points of slot 1 inside the body
    masks = torch.full((1, 120, 3), 0.1)
    masks[0, torch.arange(120), slot] = 0.8
    masks[0, 90:, 1] = 0.7  # the right twin is less confident
    masks[0, 90:, 2] = 0.2
    return points, masks, parts


def test_twins_in_one_slot_become_two_segments():
    points, masks, parts = twin_cloud()
    out = split_disconnected_slots(points, masks, radius=0.1, min_points=5, min_ratio=0.5)
    assert out.shape == (1, 120, 4)
    hard = out[0].argmax(-1)
    assert set(hard[60:90].tolist()) == {1} and set(hard[90:].tolist()) == {3}
    assert set(hard[3:60].tolist()) == {0}
    assert set(hard[:3].tolist()) == {1}, "a piece under min_points stays with its slot"
    # the moved piece keeps its probabilities, alone on its points; elsewhere nothing changes
    torch.testing.assert_close(out[0, 90:, 3], masks[0, 90:, 1])
    assert torch.all(out[0, 90:, :3] == 0)
    torch.testing.assert_close(out[0, :90, :3], masks[0, :90])
    # the split is what raises the score: before, one segment covered both twins
    before, after = SegmentationMetrics(), SegmentationMetrics()
    before.update(masks, parts[None] + 1, ["a"])
    after.update(out, parts[None] + 1, ["a"])
    assert float(after.compute()["AP"]) > float(before.compute()["AP"])


def test_min_ratio_keeps_small_pieces_with_their_slot():
    points, masks, _ = twin_cloud()
    masks[0, 100:, 1], masks[0, 100:, 2] = 0.1, 0.8  # the right piece of slot 1: 10 points
    kept = split_disconnected_slots(points, masks, radius=0.1, min_points=5, min_ratio=0.5)
    assert kept.shape[-1] == 3 and torch.equal(kept, masks)
    split = split_disconnected_slots(points, masks, radius=0.1, min_points=5, min_ratio=0.3)
    assert split.shape[-1] == 4


def test_pieces_ranked_last_cost_no_ap_when_they_match_no_part():
    # part 1 is one rigid part sampled as two blobs apart; its slot is a true positive, and the
    # split cuts off the smaller blob, which matches no part but is the most confident slot
    gen = torch.Generator().manual_seed(4)
    body = torch.rand(60, 3, generator=gen) * 0.1
    near = torch.rand(40, 3, generator=gen) * 0.1 + torch.tensor([0.6, 0.0, 0.0])
    far = torch.rand(30, 3, generator=gen) * 0.1 + torch.tensor([1.2, 0.0, 0.0])
    points = torch.cat([body, near, far])[None]
    parts = torch.cat([torch.zeros(60), torch.ones(70)]).long()[None]
    masks = torch.full((1, 130, 2), 0.2)
    masks[0, :60, 0], masks[0, 60:100, 1] = 0.8, 0.6
    masks[0, 100:, 1], masks[0, 100:, 0] = 0.95, 0.05

    def ap(m: torch.Tensor) -> float:
        metric = SegmentationMetrics()
        metric.update(m, parts + 1, ["a"])
        return float(metric.compute()["AP"])

    plain = split_disconnected_slots(points, masks, radius=0.2, min_points=5, min_ratio=0.5)
    last = split_disconnected_slots(points, masks, radius=0.2, min_points=5, min_ratio=0.5,
                                    piece_confidence_scale=1e-3)
    assert torch.equal(plain.argmax(-1), last.argmax(-1)) and plain.shape[-1] == 3
    torch.testing.assert_close(last[0, 100:], 1e-3 * plain[0, 100:])
    assert torch.all(last[0, 100:, :2] == 0), "no tie with another slot can take the argmax"
    torch.testing.assert_close(last[0, :100], plain[0, :100])
    assert ap(masks) == pytest.approx(1.0)
    assert ap(plain) < 0.9, "the confident false piece ranks before a true positive"
    assert ap(last) == pytest.approx(1.0)


def test_split_commutes_with_rigid_motions():
    gen = torch.Generator().manual_seed(3)
    blobs = torch.arange(6).repeat_interleave(25)  # 6 blobs, each slot holds two of them
    centres = torch.rand(6, 3, generator=gen) * 3.0
    points = (centres[blobs] + 0.1 * torch.rand(150, 3, generator=gen))[None].repeat(2, 1, 1)
    logits = torch.rand(2, 150, 3, generator=gen) + 3.0 * torch.nn.functional.one_hot(blobs % 3)
    masks = logits.softmax(-1)
    rot = random_rotation((2,), generator=gen)
    moved = points @ rot.transpose(1, 2) + torch.tensor([0.3, -1.0, 2.0])
    a = split_disconnected_slots(points, masks, 0.12, min_points=3, min_ratio=0.2)
    b = split_disconnected_slots(moved, masks, 0.12, min_points=3, min_ratio=0.2)
    assert a.shape[-1] == 6
    torch.testing.assert_close(a, b)


def test_bad_arguments_are_refused():
    points = torch.rand(1, 10, 3)
    with pytest.raises(ValueError, match="radius must be > 0"):
        radius_connected_components(points, torch.zeros(1, 10, dtype=torch.long), 0.0)
    with pytest.raises(ValueError, match="masks must be"):
        split_disconnected_slots(points, torch.rand(1, 9, 4), 0.1)
    with pytest.raises(ValueError, match="min_ratio"):
        split_disconnected_slots(points, torch.rand(1, 10, 4), 0.1, min_ratio=2.0)
    with pytest.raises(ValueError, match="piece_confidence_scale"):
        split_disconnected_slots(points, torch.rand(1, 10, 4), 0.1, piece_confidence_scale=0.0)


@pytest.mark.parametrize(("model", "entry"), [("ours_unsup", "train"), ("dbscan", "eval")])
def test_postprocess_config_reaches_the_module(model, entry, tmp_path):
    points, masks, _ = twin_cloud()
    cfg = compose_config([f"model={model}", "postprocess=split_components"], tmp_path, entry)
    module = instantiate(cfg.model.module)
    assert module.mask_postprocess is not None
    out = module.mask_postprocess(points, masks)
    assert out.shape[-1] == 4  # the dataset's component_radius (0.12) separates the twins
    none = instantiate(compose_config([f"model={model}"], tmp_path, entry).model.module)
    assert none.mask_postprocess is None


def test_demo_experiment_merges_slots_and_ranks_split_pieces_last(tmp_path):
    points, masks, _ = twin_cloud()
    module = instantiate(compose_config(["experiment=demo"], tmp_path).model.module)
    assert module.loss.merge_weight > 0
    out = module.mask_postprocess(points, masks)
    assert out.shape[-1] == 4, "the demo splits the twins apart"
    moved = out[0].argmax(-1) == 3
    assert out[0, moved, 3].max() < masks[0].min(), "their piece ranks after every segment"
