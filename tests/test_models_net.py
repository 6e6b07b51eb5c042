"""MultibodyNet from the Hydra configs: output contract and gradient flow to every parameter."""

import hydra
import pytest
import torch
from omegaconf import OmegaConf

CONFIGS = ("epn", "epn_global", "pointconv")


def _instantiate(name, num_slots=4):
    node = OmegaConf.load(f"conf/model/net/{name}.yaml")
    scale = {"radius": 0.25, "num_slots": num_slots}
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
        "rot_logits": (2, 4, a), "feats1": (2, 128, a, d), "feats2": (2, 128, a, d),
    }  # fmt: skip
    assert {k: tuple(v.shape) for k, v in out.items()} == expect
    target = torch.randn(3, 3, generator=gen)
    loss = sum(v.square().mean() for k, v in out.items() if k != "rot")
    loss = loss + (out["rot"] - target).square().mean() + out["rot_logits"].logsumexp(-1).mean()
    loss.backward()
    dead = [n for n, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert dead == []


def test_authors_config_instantiates():
    net = _instantiate("epn_authors")
    assert net.backbone.level_dims == [64, 128] and net.backbone.out_dim == 192


def test_mismatched_heads_raise():
    net = _instantiate("epn")
    with pytest.raises(ValueError, match="level_dims"):
        type(net)(net.backbone, _instantiate("pointconv").seg_head, net.motion_head)
    with pytest.raises(ValueError, match=r"\(B, N, 3\)"):
        net(torch.zeros(1, 8, 3), torch.zeros(1, 9, 3))
