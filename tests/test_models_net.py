"""MultibodyNet from the Hydra configs: output contract and gradient flow to every parameter."""

import hydra
import pytest
import torch
from omegaconf import OmegaConf

CONFIGS = ("epn", "epn_global", "pointconv")


def _instantiate(name, num_slots=4):
    node = OmegaConf.load(f"conf/model/net/{name}.yaml")
    scale = {"radius": 0.25, "num_slots": num_slots, "neighbor_spread": 1}
    cfg = OmegaConf.create({"dataset": {"scale": scale}, "net": node})
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg.net)


@pytest.mark.parametrize("name", CONFIGS)
def test_contract_and_gradients_reach_every_parameter(name):
    net = _instantiate(name)
    gen = torch.Generator().manual_seed(0)
    pc1, pc2 = torch.rand(2, 128, 3, generator=gen), torch.rand(2, 128, 3, generator=gen)
    out = net(pc1, pc2)
    a = net.backbone.num_anchors
    d = net.backbone.out_dim
    expect = {
        "masks1": (2, 128, 4), "masks2": (2, 128, 4), "rot": (2, 4, 3, 3), "trans": (2, 4, 3),
        "rot_logits": (2, 4, a), "rot_candidates": (2, 4, a, 3, 3), "slots2": (2, 4),
        "feats1": (2, 128, a, d), "feats2": (2, 128, a, d),
    }  # fmt: skip
    assert {k: tuple(v.shape) for k, v in out.items()} == expect
    target = torch.randn(3, 3, generator=gen)
    assert (out["slots2"] == torch.arange(4)).all()  # no flow: slot s is slot s
    loss = sum(v.square().mean() for k, v in out.items() if k not in ("rot", "slots2"))
    loss = loss + (out["rot"] - target).square().mean() + out["rot_logits"].logsumexp(-1).mean()
    loss.backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert dead == []


class SlotShuffledSegHead(torch.nn.Module):
    """A segmentation head whose frame-2 half (the second half of the batch) has its slots
    reordered: ``out[..., k] = masks[..., perm[k]]``."""

    def __init__(self, seg_head, perm):
        super().__init__()
        self.seg_head, self.perm = seg_head, perm

    def forward(self, points, levels):
        masks = self.seg_head(points, levels)
        half = len(masks) // 2
        return torch.cat([masks[:half], masks[half:][..., self.perm]])


def test_a_flow_matches_the_slots_of_the_two_frames():
    """frame 2 = frame 1 shifted, its slots reordered; flow = the shift: each slot of frame 1
    is matched to its reordered slot, and the motion is the one of unshuffled slots."""
    net = _instantiate("epn")
    gen = torch.Generator().manual_seed(0)
    pc1 = torch.rand(1, 128, 3, generator=gen)
    pc2, flow = pc1 + torch.tensor([0.3, 0.0, 0.0]), torch.tensor([0.3, 0.0, 0.0]).expand(1, 128, 3)
    perm = torch.tensor([2, 0, 3, 1])
    with torch.no_grad():
        base = net(pc1, pc2, flow)
        net.seg_head = SlotShuffledSegHead(net.seg_head, perm)
        shuffled = net(pc1, pc2, flow)
    assert (base["slots2"] == torch.arange(4)).all()
    assert (shuffled["slots2"][0] == perm.argsort()).all()
    torch.testing.assert_close(shuffled["rot"], base["rot"])
    torch.testing.assert_close(shuffled["trans"], base["trans"])


def test_authors_config_instantiates():
    net = _instantiate("epn_authors")
    assert net.backbone.level_dims == [64, 128] and net.backbone.out_dim == 192


def test_mismatched_heads_raise():
    net = _instantiate("epn")
    with pytest.raises(ValueError, match="level_dims"):
        type(net)(net.backbone, _instantiate("pointconv").seg_head, net.motion_head)
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        net(torch.zeros(1, 8, 3), torch.zeros(1, 9, 3))
