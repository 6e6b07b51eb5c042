import inspect
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from multibody.data.common import DataFormatError, PairKey
from multibody.data.flow_preds import read_pair_flow, write_scene_flows, write_view_sel
from multibody.flow import NeuralPriorFlow, NoisyGroundTruthFlow, PrecomputedFlow, chamfer_per_pair
from multibody.geometry.rotations import axis_angle_to_matrix, random_rotation


class FakeDataset:
    """The two things a flow source may use: ``pairs`` and ``load_precomputed_flow``."""

    def __init__(self, root, num_points):
        self.root, self.num_points = root, num_points
        self.pairs = [PairKey("s0", 0, 1), PairKey("s0", 1, 2), PairKey("s1", 0, 1)]

    def load_precomputed_flow(self, index, method="flowstep3d"):
        key = self.pairs[index]
        return read_pair_flow(self.root, method, key.scene, key.k, key.l, self.num_points)


def two_part_pair(n: int, seed: int):
    """Two boxes: one rotates 0.15 rad about y and translates, one translates. pc2 shuffled."""
    g = torch.Generator().manual_seed(seed)
    a = torch.rand(n // 2, 3, generator=g) * torch.tensor([0.4, 0.2, 0.3]) - torch.tensor(
        [0.5, 0, 0]
    )
    b = torch.rand(n - n // 2, 3, generator=g) * 0.3 + torch.tensor([0.2, 0.0, 0.0])
    rot = axis_angle_to_matrix(torch.tensor([0.0, 0.15, 0.0]))
    moved_a = (a - a.mean(0)) @ rot.T + a.mean(0) + torch.tensor([0.05, 0.02, 0.0])
    moved_b = b + torch.tensor([-0.04, 0.0, 0.06])
    pc1, pc2 = torch.cat([a, b]), torch.cat([moved_a, moved_b])
    return pc1, pc2[torch.randperm(n, generator=g)], pc2 - pc1


def make_batch(pairs, aug_rot=None):
    pc1, pc2, flow = (torch.stack(x) for x in zip(*pairs, strict=True))
    b = pc1.shape[0]
    rot = torch.eye(3).expand(b, 3, 3) if aug_rot is None else aug_rot
    t = rot.transpose(-1, -2)
    return {
        "pc1": pc1 @ t,
        "pc2": pc2 @ t,
        "flow": flow @ t,
        "pair_index": torch.arange(b),
        "aug_rot": rot,
    }


def epe(pred, gt):
    return (pred - gt).norm(dim=-1).mean(-1)


# ---------------------------------------------------------------- PrecomputedFlow


def test_precomputed_flow_reads_files_and_rotates(tmp_path, rng):
    n = 8
    write_view_sel(tmp_path, "flowstep3d")
    scene_flows = {s: torch.randn(6, n, 3, generator=rng).numpy() for s in ("s0", "s1")}
    for scene, flows in scene_flows.items():
        write_scene_flows(tmp_path, "flowstep3d", scene, flows)
    ds = FakeDataset(tmp_path, n)
    rot = random_rotation((3,), rng)
    batch = {"pc1": torch.zeros(3, n, 3), "pair_index": torch.tensor([2, 1, 0]), "aug_rot": rot}
    out = PrecomputedFlow("flowstep3d")(batch, ds)
    # view_sel rows: (0, 1) is row 0, (1, 2) is row 2.
    expected = torch.from_numpy(
        np.stack([scene_flows["s1"][0], scene_flows["s0"][2], scene_flows["s0"][0]])
    )
    assert torch.allclose(out, expected @ rot.transpose(-1, -2), atol=1e-6)


def test_precomputed_flow_errors(tmp_path):
    ds = FakeDataset(tmp_path, 8)
    batch = {
        "pc1": torch.zeros(1, 8, 3),
        "pair_index": torch.tensor([0]),
        "aug_rot": torch.eye(3)[None],
    }
    with pytest.raises(DataFormatError, match="missing"):
        PrecomputedFlow("flowstep3d")(batch, ds)
    write_view_sel(tmp_path, "other")
    write_scene_flows(tmp_path, "other", "s0", np.zeros((6, 8, 3)))
    batch["pc1"] = torch.zeros(1, 5, 3)
    with pytest.raises(ValueError, match="for a batch with pc1"):
        PrecomputedFlow("other")(batch, FakeDataset(tmp_path, 8))
    with pytest.raises(ValueError, match="method"):
        PrecomputedFlow("")


# ---------------------------------------------------------------- NoisyGroundTruthFlow


def test_noisy_gt_statistics_and_determinism(rng):
    n = 4000
    pairs = [two_part_pair(n, seed) for seed in (0, 1)]
    batch = make_batch(pairs)
    exact = NoisyGroundTruthFlow(noise_std=0.0, outlier_ratio=0.0)(batch, None)
    assert torch.equal(exact, batch["flow"])
    out = NoisyGroundTruthFlow(noise_std=0.02, outlier_ratio=0.1, outlier_std=0.5, seed=3)(
        batch, None
    )
    err = out - batch["flow"]
    big = err.norm(dim=-1) > 0.2  # outliers (|N(0, 0.5)^3| is rarely below 0.2)
    assert abs(big.float().mean().item() - 0.1 * 0.9) < 0.02
    inlier_std = err[~big].std().item()
    assert abs(inlier_std - 0.02) < 0.002
    # Same pair, other augmentation: the same noisy flow, seen in the other frame.
    rot = random_rotation((2,), rng)
    rotated = NoisyGroundTruthFlow(noise_std=0.02, outlier_ratio=0.1, outlier_std=0.5, seed=3)(
        make_batch(pairs, rot), None
    )
    assert torch.allclose(rotated, out @ rot.transpose(-1, -2), atol=1e-5)


def test_noisy_gt_rejects_bad_arguments():
    with pytest.raises(ValueError, match="outlier_ratio"):
        NoisyGroundTruthFlow(outlier_ratio=1.5)
    with pytest.raises(ValueError, match="noise_std"):
        NoisyGroundTruthFlow(noise_std=-1.0)


# ---------------------------------------------------------------- NeuralPriorFlow


def test_chamfer_matches_slow_reference(rng):
    a, b = torch.randn(2, 7, 3, generator=rng), torch.randn(2, 5, 3, generator=rng)
    ref = []
    for x, y in zip(a, b, strict=True):
        d = ((x[:, None] - y[None]) ** 2).sum(-1)
        ref.append(d.min(1).values.mean() + d.min(0).values.mean())
    assert torch.allclose(chamfer_per_pair(a, b), torch.stack(ref), atol=1e-6)
    assert chamfer_per_pair(a, a).abs().max() < 1e-6


@pytest.fixture(scope="module")
def nsfp_run():
    pairs = [two_part_pair(192, seed) for seed in (0, 1)]
    source = NeuralPriorFlow(max_iters=200, patience=30, seed=0)
    batch = make_batch(pairs)
    flow = source(batch, None)
    return source, pairs, batch, flow


def test_nsfp_reduces_epe_on_rigid_two_part_pair(nsfp_run):
    source, _, batch, flow = nsfp_run
    zero = epe(torch.zeros_like(flow), batch["flow"])
    got = epe(flow, batch["flow"])
    print(f"NSFP EPE3D {got.tolist()} vs zero-flow {zero.tolist()}")
    assert (got < 0.25 * zero).all()
    assert (source.last_iters <= 200).all() and (source.last_iters > 30).all()


def test_nsfp_deterministic_batch_and_augmentation_independent(nsfp_run, rng):
    source, pairs, batch, flow = nsfp_run
    again = NeuralPriorFlow(max_iters=200, patience=30, seed=0)
    assert torch.equal(again(batch, None), flow)
    # Pair 1 alone (given the same pair_index) and under an augmentation: the same flow.
    rot = random_rotation((1,), rng)
    alone = make_batch(pairs[1:], rot)
    alone["pair_index"] = torch.tensor([1])
    with torch.inference_mode():  # validation-style caller
        out = again(alone, None)
    assert torch.allclose(out, flow[1:] @ rot.transpose(-1, -2), atol=1e-3)


def test_nsfp_early_stopping_and_arguments():
    pairs = [two_part_pair(64, 0)]
    source = NeuralPriorFlow(max_iters=500, patience=5, min_delta=1.0, cycle_weight=0.0)
    source(make_batch(pairs), None)
    assert source.last_iters.tolist() == [6]  # first iteration improves on inf, then 5 stale
    with pytest.raises(ValueError, match="patience"):
        NeuralPriorFlow(patience=0)
    with pytest.raises(ValueError, match="lr"):
        NeuralPriorFlow(lr=0.0)


@pytest.mark.parametrize(
    ("name", "cls"),
    [
        ("precomputed", PrecomputedFlow),
        ("neural_prior", NeuralPriorFlow),
        ("noisy_gt", NoisyGroundTruthFlow),
    ],
)
def test_hydra_configs_instantiate_with_every_argument(name, cls):
    conf = OmegaConf.load(Path(__file__).parents[1] / "conf" / "flow_source" / f"{name}.yaml")
    params = set(inspect.signature(cls.__init__).parameters) - {"self"}
    assert set(conf) - {"_target_"} == params  # every hyper-parameter is set in the YAML
    assert isinstance(instantiate(conf), cls)
