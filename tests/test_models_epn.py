"""EPN backbone: exact anchor-permutation equivariance, translation invariance, fast path."""

import hydra
import pytest
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf

from multibody.geometry import sampling
from multibody.geometry.so3 import anchor_permutation, icosahedral_group
from multibody.models import EPNBackbone, PointConvBackbone
from multibody.models.common import anchors_for, instance_norm, instance_norm_leaky_relu
from multibody.models.epn import (
    _column_inverse,
    intra_kernel_indices,
    kernel_permutation,
    kernel_points,
    neighbourhood,
)

LAYERS = [
    {"channels": 6, "stride": 2, "radius": 1.0, "neighbors": 12},
    {"channels": 6, "stride": 1, "radius": 1.4, "neighbors": 12},
    {"channels": 8, "stride": 1, "radius": 1.4, "neighbors": 12},
    {"channels": 10, "stride": 2, "radius": 2.0, "neighbors": 12},
]
GROUP_ELEMENTS = (3, 17, 42, 59)


def _cloud(n=128, seed=0):
    return torch.rand(2, n, 3, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)


def _max_rel(a, b):
    return float((a - b).abs().max() / b.abs().max()) if b.numel() else 0.0


def _check_equivariance(net, x):
    out = net(x)
    group = icosahedral_group().double()
    shift = torch.tensor([0.7, -1.3, 2.1], dtype=torch.float64)
    for g in GROUP_ELEMENTS:
        moved = net(x @ group[g].T + shift)
        perm = anchor_permutation(g)
        assert _max_rel(moved.feats, out.feats[:, :, perm]) < 1e-4
        for (xyz0, f0), (xyz1, f1) in zip(out.levels, moved.levels, strict=True):
            assert torch.allclose(xyz1, xyz0 @ group[g].T + shift, atol=1e-9)  # same centers
            assert _max_rel(f1, f0[:, :, perm]) < 1e-4
    # the features are not trivially anchor-symmetric, so the permutation check has teeth
    assert _max_rel(out.feats[:, :, anchor_permutation(3)], out.feats) > 1e-2
    return out


@pytest.mark.parametrize(("layout", "spread"), [("ico13", 1), ("epn24", 1), ("ico13", 3)])
def test_backbone_equivariant_to_group_rotations_and_translations(layout, spread):
    torch.manual_seed(0)
    net = EPNBackbone(0.3, LAYERS, kernel_layout=layout, feature_levels=[0, 1],
                      neighbor_spread=spread).double()  # fmt: skip
    out = _check_equivariance(net, _cloud())
    assert out.feats.shape == (2, 128, 60, 18)
    assert [tuple(f.shape) for _, f in out.levels] == [(2, 64, 60, 8), (2, 32, 60, 10)]


def test_neighbor_spread_reaches_further_at_the_same_neighbour_count():
    x = _cloud(256, seed=2)
    reach = {}
    for spread in (1, 4):
        net = EPNBackbone(0.3, LAYERS, neighbor_spread=spread).double()
        nbhd = net._neighbourhood(x, x, net.specs[0])
        dist = (sampling.gather_points(x, nbhd.idx) - x[:, :, None]).norm(dim=-1)
        reach[spread] = float(dist.max(dim=-1).values.median())
        assert nbhd.idx.shape == (2, 256, 12)
    # the 12 nearest of 256 points in a unit cube stay well inside the 0.3 ball; spread
    # across it, they reach its edge (strictly inside)
    assert reach[1] < 0.8 * 0.3 < reach[4] < 0.3


@pytest.mark.parametrize("spread", [1, 4])
def test_default_config_backbone_equivariant(spread):
    node = OmegaConf.load("conf/model/net/epn.yaml").backbone
    scale = {"radius": 0.2, "neighbor_spread": spread}
    cfg = OmegaConf.create({"dataset": {"scale": scale}, "backbone": node})
    torch.manual_seed(0)
    net = hydra.utils.instantiate(cfg.backbone).double()
    _check_equivariance(net, _cloud(256, seed=1))


def test_symmetric_kernel_fast_path_matches_rotated_kernel_path():
    torch.manual_seed(0)
    fast = EPNBackbone(0.3, LAYERS).double()
    slow = EPNBackbone(0.3, LAYERS).double()
    slow.load_state_dict(fast.state_dict())
    for layer in slow.layers:
        layer.kernel_perm = None  # forces the explicit per-anchor kernel rotation
    x = _cloud()
    # the float32 anchors rotate the explicit kernel with ~1e-7 rounding
    assert _max_rel(slow(x).feats, fast(x).feats) < 1e-5


def test_kernel_layouts():
    anchors = anchors_for(60)
    k = kernel_points("ico13")
    assert k.shape == (13, 3) and float(k[0].norm()) == 0
    assert torch.allclose(k[1:].norm(dim=-1), torch.ones(12), atol=1e-6)
    perm = kernel_permutation(k, anchors)
    assert perm is not None and (perm.sort(dim=1).values == torch.arange(13)).all()
    assert kernel_permutation(kernel_points("epn24"), anchors) is None
    with pytest.raises(ValueError, match="kernel_layout"):
        kernel_points("cube")


def test_padded_neighbours_get_zero_weight():
    x = torch.tensor([[[0.0, 0, 0], [0.05, 0, 0], [3.0, 0, 0], [4.0, 0, 0]]])
    kernel = kernel_points("ico13") * 0.07
    nb = neighbourhood(x[:, :1], x, 0.1, 4, kernel, 0.005, None)
    assert nb.idx[0, 0].tolist() == [0, 1, 0, 0]
    assert nb.weights.shape == (1, 1, 13, 4)
    assert (nb.weights[0, 0, :, 2:] == 0).all() and nb.weights[0, 0, 0, 0] == 1


def test_pointconv_backbone_interface():
    torch.manual_seed(0)
    net = PointConvBackbone(0.3, LAYERS)
    out = net(_cloud().float())
    assert out.feats.shape == (2, 128, 1, 10) and net.num_anchors == 1


def test_authors_config_parameter_count():
    # The reference EPN stack counts 856,224; we drop the first layer's dead skip (64) and the skip
    # biases that InstanceNorm cancels (32 + 64 + 64 + 64 + 128).
    node = OmegaConf.load("conf/model/net/epn_authors.yaml").backbone
    scale = {"radius": 0.2, "neighbor_spread": 1}
    cfg = OmegaConf.create({"dataset": {"scale": scale}, "backbone": node})
    net = hydra.utils.instantiate(cfg.backbone)
    assert sum(p.numel() for p in net.parameters()) == 856_224 - 64 - 352


def test_bad_layers_raise():
    with pytest.raises(ValueError, match=r"layers\[0\] lacks"):
        EPNBackbone(0.2, [{"channels": 4, "stride": 2}])
    with pytest.raises(ValueError, match="feature_levels"):
        EPNBackbone(0.2, LAYERS, feature_levels=[5])


def _forward_backward(net, x):
    """Features of every level and the gradients of all parameters for a fixed loss."""
    net.zero_grad()
    out = net(x)
    gen = torch.Generator().manual_seed(1)
    feats = [out.feats] + [f for _, f in out.levels]
    loss = sum((f * torch.randn(f.shape, generator=gen, dtype=f.dtype)).sum() for f in feats)
    loss.backward()
    return feats, {name: p.grad.clone() for name, p in net.named_parameters()}


def _default_backbone(fused):
    node = OmegaConf.load("conf/model/net/epn.yaml").backbone
    scale = {"radius": 0.2, "neighbor_spread": 1}
    cfg = OmegaConf.create({"dataset": {"scale": scale}, "backbone": node})
    return hydra.utils.instantiate(cfg.backbone, fused=fused)


@pytest.mark.parametrize(
    ("make", "dtype", "tol"),
    [
        (lambda fused: EPNBackbone(0.3, LAYERS, fused=fused), torch.float64, 1e-10),
        (lambda fused: PointConvBackbone(0.3, LAYERS, fused=fused), torch.float64, 1e-10),
        (_default_backbone, torch.float32, 1e-5),
    ],
    ids=["epn", "pointconv", "default-float32"],
)
def test_fused_kernels_match_plain_autograd(monkeypatch, make, dtype, tol):
    # a small chunk budget splits every layer into many chunks of 1-9 rows, uneven at the end
    monkeypatch.setattr(sampling, "CHUNK_BYTES", 110_000)
    torch.manual_seed(0)
    fused, plain = make(True).to(dtype), make(False).to(dtype)
    plain.load_state_dict(fused.state_dict())
    x = _cloud().to(dtype)
    (feats_f, grads_f), (feats_p, grads_p) = (
        _forward_backward(fused, x),
        _forward_backward(plain, x),
    )
    for f, p in zip(feats_f, feats_p, strict=True):
        assert _max_rel(f, p) < tol
    assert grads_p.keys() == grads_f.keys() and len(grads_p) > 0
    for name, g in grads_p.items():
        assert g.abs().max() > 0, name  # the comparison is not vacuous
        assert _max_rel(grads_f[name], g) < tol, name


@pytest.mark.parametrize("slope", [0.01, 0.0])
def test_fused_norm_activation_matches_composition(slope):
    x = (torch.randn(3, 20, 60, 5, dtype=torch.float64) * 3 + 1).requires_grad_()
    grad = torch.randn_like(x)
    fused = instance_norm_leaky_relu(x, 1e-5, slope)
    plain = F.leaky_relu(F.instance_norm(x.flatten(1, 2).transpose(1, 2), eps=1e-5), slope)
    plain = plain.transpose(1, 2).view_as(x)
    assert torch.allclose(fused, plain, atol=1e-10)
    assert torch.allclose(
        instance_norm(x, 1e-5),
        F.instance_norm(x.flatten(1, 2).transpose(1, 2), eps=1e-5).transpose(1, 2).view_as(x),
        atol=1e-10,
    )
    (g_fused,) = torch.autograd.grad(fused, x, grad)
    (g_plain,) = torch.autograd.grad(plain, x, grad)
    assert torch.allclose(g_fused, g_plain, atol=1e-10)


def test_column_inverse_undoes_the_intra_table_and_rejects_non_permutations():
    table = intra_kernel_indices(12)
    inv = _column_inverse(table)
    cols = torch.arange(12).expand(60, 12)
    assert (table[inv, cols] == torch.arange(60)[:, None]).all()
    bad = table.clone()
    bad[0, 3] = bad[1, 3]
    with pytest.raises(ValueError, match="not a permutation"):
        _column_inverse(bad)
